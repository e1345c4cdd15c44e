"""PFPN with every supported algorithm: SAC, TD3, DDPG (SB3); TQC, CrossQ, TRPO, RecurrentPPO (sb3-contrib).

Contrib style: off-policy runs stop just past ``learning_starts=100`` (``learn(110)``).
"""

from __future__ import annotations

import copy
import json
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pybullet_envs_gymnasium  # noqa: F401
import pytest
import torch as th
from sb3_contrib import TQC, TRPO, CrossQ, RecurrentPPO
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.envs import FakeImageEnv, SimpleMultiObsEnv
from stable_baselines3.common.noise import NormalActionNoise

import sb3_pfpn

OFF_POLICY = [SAC, TD3, DDPG, TQC, CrossQ]
ON_POLICY = [TRPO, RecurrentPPO]
OBS = np.random.default_rng(0).normal(size=(8, 3)).astype(np.float32)  # Pendulum-v1 observations


def head_of(model: Any) -> sb3_pfpn.ParticleHead:
    return model.policy.actor.head if hasattr(model.policy, "actor") else model.policy.action_net


def make(algo: type, env: Any = "Pendulum-v1", seed: int = 0, **policy_kwargs: Any) -> Any:
    kwargs: dict[str, Any] = {}
    if algo in OFF_POLICY:
        kwargs = dict(learning_starts=100, batch_size=32, buffer_size=1000)
        if algo in (TD3, DDPG):
            kwargs["action_noise"] = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    else:
        kwargs = dict(n_steps=64, batch_size=32)
    return algo("PFPNMlpPolicy", env, seed=seed, policy_kwargs=dict(n_particles=5, **policy_kwargs), **kwargs)


def kill_particle(model: Any, k: int = 2) -> None:
    with th.no_grad():
        head_of(model).logits_net.bias[k] = -40.0


@pytest.mark.parametrize("algo", OFF_POLICY + ON_POLICY)
def test_alias_builds_a_pfpn_policy_and_learns_past_learning_starts(algo: type) -> None:
    model = make(algo)
    assert type(model.policy).__module__.startswith("sb3_pfpn.")
    model.learn(110 if algo in OFF_POLICY else 128)
    actions, _ = model.predict(OBS, deterministic=True)
    assert actions.shape == (8, 1) and np.all(np.abs(actions) <= 2.0)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


@pytest.mark.parametrize("algo", OFF_POLICY + ON_POLICY)
def test_forced_resampling_fires_and_training_goes_on(algo: type) -> None:
    model = make(algo, resample_interval=40)
    kill_particle(model)
    steps = 300 if algo in OFF_POLICY else 192
    model.learn(steps)
    head = head_of(model)
    assert int(head.n_resampled) >= 1
    assert all(th.isfinite(p).all() for p in model.policy.parameters())
    assert th.isfinite(th.as_tensor(model.predict(OBS)[0])).all()


@pytest.mark.parametrize("algo", [TD3, DDPG])
def test_target_actor_is_mirrored_on_resampling(algo: type) -> None:
    model = make(algo, resample_interval=40)
    kill_particle(model)
    seen: list[bool] = []
    original = model.policy.actor_target.head.copy_rewritten

    def spy(source: Any, plan: Any) -> None:
        original(source, plan)
        rows = plan.rows
        seen.append(bool(th.equal(model.policy.actor_target.head.logits_net.weight[rows], source.logits_net.weight[rows])))

    model.policy.actor_target.head.copy_rewritten = spy
    model.learn(300)
    assert seen and all(seen)


@pytest.mark.parametrize("algo", [TD3, DDPG])
def test_deterministic_actor_forward_is_the_mixtures_straight_through_action(algo: type) -> None:
    """The actor computes its action from the logits directly: the values and the gradients of every
    actor parameter of ``get_mixture(obs).deterministic_st()``, its no-gradient action (acting, the
    target's), and while acting the same weights fed to the statistics."""
    actor = make(algo).policy.actor
    with th.no_grad():
        actor.head.logits_net.weight.normal_()  # away from near-uniform weights
    obs = th.as_tensor(OBS)

    def run(direct: bool) -> tuple[th.Tensor, ...]:
        action = actor(obs) if direct else actor.get_mixture(obs).deterministic_st()
        params = [p for p in actor.parameters() if p.requires_grad]
        coeff = th.linspace(-1.0, 1.0, action.numel()).view_as(action)
        return action, *th.autograd.grad((coeff * action).sum(), params)

    for ours, plain in zip(run(True), run(False), strict=True):
        th.testing.assert_close(ours, plain, rtol=1e-5, atol=1e-6)
    head = actor.head
    with th.no_grad():
        th.testing.assert_close(actor(obs), actor.get_mixture(obs).mode)
        assert head.acted_states == 0  # outside acting nothing is counted
        with head.tracking():
            actor(obs)
        assert head.acted_states == len(obs)
        th.testing.assert_close(head.statistics().weight_max, actor.get_mixture(obs).weights.amax(dim=0))


def test_deterministic_actor_has_fixed_stds() -> None:
    model = make(TD3)
    assert "head.log_std" not in dict(model.policy.actor.named_parameters())
    with pytest.raises(ValueError, match="learn_std=True has no effect"):
        make(TD3, learn_std=True)


def test_sac_auto_entropy_tuning_runs_with_the_mixture() -> None:
    model = SAC("PFPNMlpPolicy", "Pendulum-v1", learning_starts=50, batch_size=32, seed=0, ent_coef="auto")
    assert model.target_entropy == -1.0
    start = float(model.log_ent_coef.detach().exp())
    model.learn(150)
    end = float(model.log_ent_coef.detach().exp())
    assert end != start and np.isfinite(end)


@pytest.mark.parametrize("algo", [SAC, TQC, CrossQ])
def test_action_log_prob_is_the_mixtures_draw_and_density(algo: type) -> None:
    """The actor's fused particle-major pass gives what ``get_mixture(obs).rsample_and_log_prob`` gives:
    the same draws from the same seed, the same values and the same gradients of every actor parameter."""
    actor = make(algo, temperature=0.7).policy.actor
    obs = th.as_tensor(OBS)

    def run(fused_path: bool) -> tuple[th.Tensor, ...]:
        th.manual_seed(3)
        if fused_path:
            action, log_prob = actor.action_log_prob(obs)
        else:
            action, log_prob = actor.get_mixture(obs).rsample_and_log_prob(temperature=actor.temperature)
        params = [p for p in actor.parameters() if p.requires_grad]
        coeff = th.linspace(-1.0, 1.0, action.numel()).view_as(action)
        return action, log_prob, *th.autograd.grad((coeff * action).sum() + 0.3 * log_prob.sum(), params)

    for ours, plain in zip(run(True), run(False), strict=True):
        th.testing.assert_close(ours, plain, rtol=1e-5, atol=1e-6)
    with th.no_grad():
        th.manual_seed(4)
        ours = actor.action_log_prob(obs)
        th.manual_seed(4)
        plain = actor.get_mixture(obs).rsample_and_log_prob()
    for a, b in zip(ours, plain, strict=True):
        th.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_squashed_actor_stays_in_bounds_on_a_bullet_task() -> None:
    model = SAC("PFPNMlpPolicy", "HalfCheetahBulletEnv-v0", learning_starts=100, batch_size=32, buffer_size=1000, seed=0)
    model.learn(110)
    obs = model.env.reset()
    for _ in range(5):
        action, _ = model.predict(obs)
        assert action.shape == (1, 6) and np.all(np.abs(action) <= 1.0)
        obs, *_ = model.env.step(action)


@pytest.mark.parametrize("algo", [SAC, TD3, TQC])
def test_cnn_and_multi_input_variants(algo: type) -> None:
    kwargs: dict[str, Any] = dict(learning_starts=20, batch_size=8, buffer_size=100, seed=0)
    img = FakeImageEnv(screen_height=36, screen_width=36, n_channels=1, discrete=False)
    algo("PFPNCnnPolicy", img, **kwargs).learn(25)
    algo("PFPNMultiInputPolicy", SimpleMultiObsEnv(random_start=False, discrete_actions=False), **kwargs).learn(25)


LOADER = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    import sb3_contrib, stable_baselines3
    name = sys.argv[1]
    algo = getattr(stable_baselines3, name, None) or getattr(sb3_contrib, name)
    model = algo.load(sys.argv[2])
    obs = np.array(json.loads(sys.argv[3]), dtype=np.float32)
    head = model.policy.actor.head if hasattr(model.policy, "actor") else model.policy.action_net
    print(json.dumps({"actions": model.predict(obs, deterministic=True)[0].tolist(),
                      "loc": head.loc.detach().tolist(), "n_resampled": int(head.n_resampled),
                      "weight_sum": head.weight_sum.tolist()}))
    """
)


@pytest.mark.parametrize("algo", OFF_POLICY + ON_POLICY)
def test_save_load_in_a_fresh_process(algo: type, tmp_path: Path, fresh_python: Callable[..., dict]) -> None:
    model = make(algo, resample_interval=40)
    kill_particle(model)
    model.learn(200 if algo in OFF_POLICY else 128)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = fresh_python(LOADER, algo.__name__, str(path), json.dumps(OBS.tolist()))
    head = head_of(model)
    np.testing.assert_array_equal(np.array(loaded["actions"], dtype=np.float32), model.predict(OBS, deterministic=True)[0])
    np.testing.assert_array_equal(np.array(loaded["loc"], dtype=np.float32), head.loc.detach().numpy())
    np.testing.assert_array_equal(np.array(loaded["weight_sum"], dtype=np.float32), head.weight_sum.numpy())
    assert loaded["n_resampled"] == int(head.n_resampled) >= 1


@pytest.mark.parametrize("algo", OFF_POLICY + ON_POLICY)
def test_seeded_runs_are_identical(algo: type) -> None:
    def run() -> dict[str, th.Tensor]:
        model = make(algo, seed=7, resample_interval=40)
        kill_particle(model)
        model.learn(200 if algo in OFF_POLICY else 128)
        return {k: v.clone() for k, v in model.policy.state_dict().items()}

    first, second = run(), run()
    assert first.keys() == second.keys()
    for key in first:
        assert th.equal(first[key], second[key]), key


def test_trpo_line_search_constrains_the_step() -> None:
    """After TRPO updates, the true KL (Monte Carlo) between old and new policy stays within target_kl."""
    model = TRPO(
        "PFPNMlpPolicy",
        "Pendulum-v1",
        n_steps=256,
        batch_size=256,
        target_kl=0.01,
        seed=0,
        policy_kwargs=dict(n_particles=5, resample=False),
    )
    model.learn(256)  # one rollout and one update
    old_policy = copy.deepcopy(model.policy)
    model.learn(256, reset_num_timesteps=False)  # the next rollout and update, from this policy
    obs = th.as_tensor(model.rollout_buffer.observations.reshape(-1, 3))  # the states TRPO constrained
    with th.no_grad():
        old = old_policy.get_distribution(obs).distribution
        new = model.policy.get_distribution(obs).distribution
        bound = th.distributions.kl_divergence(new, old).mean()
        th.manual_seed(0)
        x = new.sample(th.Size([256]))
        monte_carlo = (new.log_prob(x) - old.log_prob(x)).mean()
    assert 0 < float(bound) <= 0.01  # the line search accepts only steps with KL bound <= target_kl
    assert float(monte_carlo) <= float(bound) + 0.002  # and the true KL is below the bound
