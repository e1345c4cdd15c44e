"""Reference-reproducibility switches (docs/algorithms/pfpn.md): the logits-layer gain and the TD3/DDPG
tanh-space revival jitter; each is checked against the rule it claims."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC, TD3

import sb3_pfpn  # noqa: F401  (aliases)
from sb3_pfpn.common.particle_head import MIN_JITTER


def gram(weight: th.Tensor) -> th.Tensor:
    w = weight.detach().double()
    return w @ w.T


@pytest.mark.parametrize(("gain", "expected"), [(None, 1.0), (0.01, 0.01), (0.3, 0.3)])
def test_on_policy_logits_gain(gain: float | None, expected: float) -> None:
    kwargs = {} if gain is None else {"logits_gain": gain}
    model = PPO("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=kwargs, seed=0)
    layer = model.policy.action_net.logits_net
    # orthogonal rows (10 logits from a 64-wide latent) scaled by the gain; zero bias
    np.testing.assert_allclose(gram(layer.weight).numpy(), expected**2 * np.eye(10), atol=1e-6 * max(1.0, expected**2))
    assert th.count_nonzero(layer.bias) == 0
    assert model.policy.particle_options.logits_gain == gain  # saved with the model's constructor arguments


def test_off_policy_logits_gain_default_is_torch_init_and_can_be_set() -> None:
    default = SAC("PFPNMlpPolicy", "Pendulum-v1", seed=0).actor.head.logits_net
    assert not np.allclose(gram(default.weight).numpy(), np.diag(np.diag(gram(default.weight).numpy())), atol=1e-3)
    reference = SAC("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(logits_gain=1.0)).actor.head.logits_net
    np.testing.assert_allclose(gram(reference.weight).numpy(), np.eye(10), atol=1e-6)


def test_reference_td3_jitter_is_in_tanh_space() -> None:
    model = TD3("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(n_particles=8, resample_jitter=0.1))
    head = model.actor.head
    assert head.squashed and head.resample_jitter == 0.1
    loc0 = head.loc.detach().clone()
    with th.no_grad():
        head.update_statistics(th.full((1, 1, 8), 1 / 8))
        head.weight_max[0, [2, 5]] = 0.0  # particles 2 and 5 are dead
    plan = head.resample_particles()
    assert plan.count == 2
    for (i, j), (_, t) in zip(plan.entries, plan.entry_sources, strict=True):
        gap = abs(math.tanh(float(head.loc.detach()[i, j])) - math.tanh(float(loc0[i, t])))
        assert 0.1 * MIN_JITTER * 0.999 <= gap <= 0.1 * (1 + MIN_JITTER) * 1.001  # |0.1 u| in tanh space


def test_default_td3_jitter_is_the_targets_pre_tanh_std() -> None:
    model = TD3("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(n_particles=8))
    head = model.actor.head
    loc0, std0 = head.loc.detach().clone(), head.std.detach().clone()
    with th.no_grad():
        head.update_statistics(th.full((1, 1, 8), 1 / 8))
        head.weight_max[0, [2, 5]] = 0.0
    plan = head.resample_particles()
    for (i, j), (_, t) in zip(plan.entries, plan.entry_sources, strict=True):
        gap = abs(float(head.loc.detach()[i, j] - loc0[i, t]))
        assert MIN_JITTER * float(std0[i, t]) * 0.999 <= gap <= (1 + MIN_JITTER) * float(std0[i, t]) * 1.001


def test_bad_switch_values_are_refused() -> None:
    with pytest.raises(ValueError, match="resample_jitter is the tanh-space revival jitter"):
        PPO("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(resample_jitter=0.1))
    for kwargs in (dict(resample_jitter=1.5), dict(resample_jitter=0.0), dict(logits_gain=-1.0), dict(logits_gain=True)):
        with pytest.raises(ValueError, match="must be None or a number"):
            TD3("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=kwargs)


def test_mean_criterion_kills_a_particle_that_only_a_few_states_use() -> None:
    """One state in 100 gives particle 0 half the mass: alive by the reference's running max,
    dead by its mean weight (0.5/100 + ~0 < 0.05/4 threshold); the other particles live under both."""
    weights = th.full((100, 1, 4), 1 / 3)
    weights[:, 0, 0] = 1e-4
    weights[0, 0] = th.tensor([0.5, 0.5 / 3, 0.5 / 3, 0.5 / 3])
    dead = {}
    for criterion in ("max", "mean"):
        model = PPO(
            "PFPNMlpPolicy",
            "Pendulum-v1",
            seed=0,
            policy_kwargs=dict(n_particles=4, resample_criterion=criterion, resample_threshold=0.05),
        )
        head = model.policy.action_net
        head.update_statistics(weights)
        dead[criterion] = head.dead_mask()[0].tolist()
        assert f"resample_criterion={criterion!r}" in repr(head)
    assert dead["max"] == [False, False, False, False]
    assert dead["mean"] == [True, False, False, False]


def test_mean_criterion_survives_save_and_load(tmp_path) -> None:
    model = PPO("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(resample_criterion="mean"))
    model.save(tmp_path / "m.zip")
    assert PPO.load(tmp_path / "m.zip").policy.action_net.resample_criterion == "mean"


def test_unknown_criterion_is_named() -> None:
    with pytest.raises(ValueError, match="resample_criterion must be one of"):
        PPO("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(resample_criterion="median"))


@pytest.mark.parametrize("algo", [PPO, SAC])
def test_density_rule_acts_through_predict(algo) -> None:
    model = algo("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(deterministic_action="density", logits_gain=1.0))
    obs = np.array([[0.3, -0.8, 0.5]], dtype=np.float32)
    policy = model.policy
    with th.no_grad():
        obs_t = th.as_tensor(obs)
        mixture = policy.actor.get_mixture(obs_t) if algo is SAC else policy.get_distribution(obs_t).distribution
        expected = mixture.density_mode().numpy()
    expected = policy.unscale_action(expected) if algo is SAC else np.clip(expected, -2.0, 2.0)
    np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("algo", [PPO, SAC])
def test_deterministic_action_mean_is_the_weighted_particle_action(algo, tmp_path) -> None:
    """``deterministic_action="mean"`` predicts sum_k w_k f(mu_k) (f = tanh for SAC, scaled to the Box);
    the default stays the top particle's mean; the choice survives save/load."""
    obs = np.array([[0.3, -0.8, 0.5]], dtype=np.float32)
    actions = {}
    for rule in ("top", "mean"):
        model = algo("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(deterministic_action=rule, logits_gain=1.0))
        actions[rule] = model.predict(obs, deterministic=True)[0]
        policy = model.policy
        head = policy.actor.head if algo is SAC else policy.action_net
        with th.no_grad():
            obs_t = th.as_tensor(obs)
            if algo is SAC:
                mixture = policy.actor.get_mixture(obs_t)
                expected = (mixture.weights * th.tanh(head.loc)).sum(-1) if rule == "mean" else mixture.mode
                expected = policy.unscale_action(expected.numpy())
            else:
                mixture = policy.get_distribution(obs_t).distribution
                expected = ((mixture.weights * head.loc).sum(-1) if rule == "mean" else mixture.mode).numpy()
                expected = np.clip(expected, -2.0, 2.0)
        np.testing.assert_allclose(actions[rule], expected, rtol=1e-5, atol=1e-6)
        assert f"deterministic_action={rule!r}" in repr(head)
        model.save(tmp_path / f"{rule}.zip")
        loaded = algo.load(tmp_path / f"{rule}.zip")
        np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions[rule], rtol=1e-5)
    assert not np.allclose(actions["top"], actions["mean"])  # with gain 1 the weights are not uniform


def test_mixture_deterministic_rules() -> None:
    from sb3_pfpn.common.mixture import ParticleMixture

    logits = th.tensor([[[2.0, 0.0, -1.0]]])
    loc = th.tensor([[-0.5, 0.2, 1.5]])
    scale = th.full((1, 3), 0.3)
    w = th.softmax(logits, -1)
    plain, squashed = ParticleMixture(logits, loc, scale), ParticleMixture(logits, loc, scale, squash=True)
    assert th.allclose(plain.deterministic("top"), th.tensor([[-0.5]]))
    assert th.allclose(plain.deterministic("mean"), (w * loc).sum(-1)) and th.allclose(plain.deterministic("mean"), plain.mean)
    assert th.allclose(squashed.deterministic("mean"), (w * th.tanh(loc)).sum(-1))
    assert th.allclose(squashed.deterministic("top"), th.tanh(th.tensor([[-0.5]])))
    with pytest.raises(ValueError, match="unknown deterministic rule"):
        plain.deterministic("median")


def test_density_rule_picks_the_particle_mean_of_highest_mixture_density() -> None:
    """Three adjacent mid-weight particles beat a lone heavier one by density (not by weight);
    the result is checked against the density evaluated at every particle mean."""
    from sb3_pfpn.common.mixture import ParticleMixture

    loc = th.tensor([[-0.9, 0.0, 0.2, 0.4, 0.95]])
    scale = th.full((1, 5), 0.25)
    weights = th.tensor([[[0.3, 0.0, 0.23, 0.23, 0.24]]]) + 1e-6
    mixture = ParticleMixture(weights.log(), loc, scale)
    assert float(mixture.deterministic("top")) == pytest.approx(-0.9)
    density = th.stack([mixture.log_prob(loc[:, [j]].expand(1, 1)) for j in range(5)], -1)
    assert float(mixture.deterministic("density")) == pytest.approx(float(loc[0, density.argmax()]))
    assert float(mixture.deterministic("density")) == pytest.approx(0.4)  # 0.23 + 0.23 e^-0.32 + 0.24 e^-2.42 > 0.3
    squashed = ParticleMixture(weights.log(), loc, scale, squash=True)
    assert float(squashed.deterministic("density")) == pytest.approx(float(th.tanh(mixture.deterministic("density"))))
    batch = ParticleMixture(weights.log().expand(4, 1, 5), loc, scale)
    assert batch.deterministic("density").shape == (4, 1)


def test_td3_refuses_the_mean_deterministic_action() -> None:
    with pytest.raises(ValueError, match="deterministic_action must be 'top' for the TD3/DDPG"):
        TD3("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(deterministic_action="mean"))
    with pytest.raises(ValueError, match="deterministic_action must be one of"):
        PPO("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(deterministic_action="median"))


def test_particle_head_rejects_unknown_rules_directly() -> None:
    from sb3_pfpn.common.particle_head import ParticleHead

    loc, std = np.zeros((1, 3)), np.ones((1, 3))
    with pytest.raises(ValueError, match="resample_criterion must be one of"):
        ParticleHead(4, loc, std, resample_criterion="median")
    with pytest.raises(ValueError, match="deterministic_action must be one of"):
        ParticleHead(4, loc, std, deterministic_action="argmax")
