"""PFPN actor-critic policies inside real SB3 PPO and A2C."""

from __future__ import annotations

import numpy as np
import pybullet_envs_gymnasium  # noqa: F401  (registers the Bullet envs)
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.envs import FakeImageEnv, SimpleMultiObsEnv
from stable_baselines3.common.logger import configure

import sb3_pfpn
from sb3_pfpn import PFPNActorCriticCnnPolicy, PFPNActorCriticPolicy, PFPNLoggerCallback, PFPNMultiInputActorCriticPolicy
from sb3_pfpn.registration import ON_POLICY_ALIASES, add_policy_aliases


def make_policy(action_space: spaces.Box, **kwargs) -> PFPNActorCriticPolicy:
    obs_space = spaces.Box(-1.0, 1.0, (5,))
    return PFPNActorCriticPolicy(obs_space, action_space, lambda _: 3e-4, **kwargs)


@pytest.mark.parametrize("m", [1, 17])
def test_shapes(m: int) -> None:
    policy = make_policy(spaces.Box(-1.0, 1.0, (m,)), n_particles=7)
    obs = th.randn(11, 5)
    actions, values, log_prob = policy(obs)
    assert actions.shape == (11, m) and values.shape == (11, 1) and log_prob.shape == (11,)
    assert policy.action_net.loc.shape == (m, 7) and policy.action_net.log_std.shape == (m, 7)
    dist = policy.get_distribution(obs)
    assert dist.distribution.logits.shape == (11, m, 7)
    assert dist.entropy().shape == (11,)
    assert policy.predict(np.zeros(5, dtype=np.float32))[0].shape == (m,)


def test_particles_cover_the_real_bounds() -> None:
    low, high = np.array([-2.0, 0.0, -0.5]), np.array([2.0, 5.0, 0.5])
    policy = make_policy(spaces.Box(low.astype(np.float32), high.astype(np.float32)), n_particles=5)
    loc, std = policy.get_particles()
    th.testing.assert_close(loc[:, 0], th.tensor(low, dtype=th.float32))
    th.testing.assert_close(loc[:, -1], th.tensor(high, dtype=th.float32))
    spacing = th.tensor((high - low) / 4, dtype=th.float32)
    th.testing.assert_close(loc.diff(dim=1), spacing[:, None].expand(3, 4))
    th.testing.assert_close(std, spacing[:, None].expand(3, 5))


def test_action_range_overrides_infinite_bounds() -> None:
    policy = make_policy(spaces.Box(-np.inf, np.inf, (2,)), n_particles=3, action_range=(-3.0, 3.0))
    loc, _ = policy.get_particles()
    th.testing.assert_close(loc, th.tensor([[-3.0, 0.0, 3.0]] * 2))


def test_initial_weights_are_near_uniform_with_sb3_gain_and_state_dependent_by_default() -> None:
    obs = th.randn(64, 5)
    sb3_style = make_policy(spaces.Box(-1.0, 1.0, (3,)), logits_gain=0.01)  # the 0.1 default
    w = sb3_style.get_distribution(obs).distribution.weights
    assert th.allclose(w, th.full_like(w, 0.1), atol=0.01)
    reference = make_policy(spaces.Box(-1.0, 1.0, (3,)))  # the reference's gain 1.0, the default since 0.2
    w = reference.get_distribution(obs).distribution.weights
    assert not th.allclose(w, th.full_like(w, 0.1), atol=0.01)
    assert float(w.std(dim=0).mean()) > 0.01  # the weights differ across states from the start


def test_evaluate_actions_agrees_with_get_distribution() -> None:
    policy = make_policy(spaces.Box(-1.0, 1.0, (4,)))
    with th.no_grad():
        policy.action_net.logits_net.weight.normal_()  # away from uniform
    obs, actions = th.randn(32, 5), th.randn(32, 4) * 3  # includes actions outside the bounds
    _, log_prob, entropy = policy.evaluate_actions(obs, actions)
    dist = policy.get_distribution(obs)
    th.testing.assert_close(log_prob, dist.log_prob(actions))
    th.testing.assert_close(entropy, dist.entropy())
    # and the collection path scores its own samples with the same density
    policy.set_training_mode(False)
    th.manual_seed(0)
    sampled, _, lp = policy(obs)
    th.testing.assert_close(lp, policy.get_distribution(obs).log_prob(sampled))


def test_forward_scores_its_draw_and_predict_only_samples() -> None:
    """forward() samples and scores in one pass; predict() draws the same action without scoring it."""
    policy = make_policy(spaces.Box(-1.0, 1.0, (4,)))
    policy.set_training_mode(False)
    obs = th.randn(8, 5)
    th.manual_seed(1)
    with th.no_grad():
        actions, _, _ = policy(obs)
    assert policy.action_dist.score_draws is False  # set for the call only
    assert policy.action_dist.distribution._scored is not None
    th.manual_seed(1)
    predicted, _ = policy.predict(obs.numpy(), deterministic=False)
    assert policy.action_dist.distribution._scored is None
    np.testing.assert_allclose(predicted, np.clip(actions.numpy(), -1.0, 1.0), rtol=1e-6)


class _Collector:
    """Stands in for an SB3 algorithm at its acting call: ``collect_rollouts`` calling ``self.policy(obs)``.

    The policy tells acting steps apart by this caller (``called_from_collection``); the real
    collection path is also run by ``test_resampling_in_ppo_keeps_every_rollout_consistent``.
    """

    def __init__(self, policy: PFPNActorCriticPolicy) -> None:
        self.policy = policy

    def collect_rollouts(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        with th.no_grad():
            return self.policy(obs)


def test_collection_step_draws_and_scores_without_a_mixture_object() -> None:
    """An acting step inside collect_rollouts: the draw of ParticleMixture.sample for one seed, scored
    exactly, the weights queued as acted states; the mixture object is built only when asked for."""
    policy = make_policy(spaces.Box(-1.0, 1.0, (4,)), n_particles=6)
    with th.no_grad():
        policy.action_net.logits_net.weight.normal_()  # away from uniform
    policy.set_training_mode(False)
    obs = th.randn(8, 5)
    head, dist = policy.action_net, policy.action_dist
    queued = head.queued_states
    th.manual_seed(3)
    actions, _, log_prob = _Collector(policy).collect_rollouts(obs)
    assert head.queued_states == queued + 8
    assert dist._mixture is None and dist._draw is not None  # no mixture object on the acting path
    with th.no_grad():
        reference = policy.get_distribution(obs).distribution
        th.manual_seed(3)
        th.testing.assert_close(actions, reference.sample(), rtol=0, atol=0)
        th.testing.assert_close(log_prob, reference.log_prob(actions))
    # the acting step's distribution, once asked for, is the same mixture
    policy.set_training_mode(False)
    th.manual_seed(4)
    _Collector(policy).collect_rollouts(obs)
    acting = dist.distribution  # built now, from the step's parameters
    with th.no_grad():
        full = policy.get_distribution(obs)
    th.testing.assert_close(acting.weights, full.distribution.weights)
    th.testing.assert_close(dist.entropy(), full.entropy())
    th.testing.assert_close(dist.mode(), full.mode())


def test_collection_step_score_is_not_reused_for_another_tensor() -> None:
    policy = make_policy(spaces.Box(-1.0, 1.0, (3,)))
    policy.set_training_mode(False)
    obs = th.randn(5, 5)
    _, _, log_prob = _Collector(policy).collect_rollouts(obs)
    dist = policy.action_dist
    assert dist._draw is not None
    actions = dist._draw[0]  # the draw itself (forward returns a reshaped view of it)
    assert dist.log_prob(actions).requires_grad  # with gradients enabled: the density pass, not the score
    other = actions.clone()
    with th.no_grad():
        assert dist.log_prob(actions) is log_prob
        assert dist.log_prob(other) is not log_prob
        th.testing.assert_close(dist.log_prob(other), log_prob)
        moved = dist.log_prob(other + 0.3)
        th.testing.assert_close(moved, policy.get_distribution(obs).log_prob(other + 0.3))
        assert not th.allclose(moved, log_prob)


def test_acting_distribution_refuses_squashed_mixtures() -> None:
    from sb3_pfpn.common.distributions import PFPNDistribution

    with pytest.raises(ValueError, match="unsquashed"):
        PFPNDistribution(2, squash=True).acting_distribution(th.zeros(1, 2, 3), th.zeros(2, 3), th.zeros(2, 3))


def test_deterministic_predict_is_the_argmax_particle_clipped() -> None:
    policy = make_policy(spaces.Box(-0.5, 0.5, (3,)), action_range=(-2.0, 2.0), n_particles=9)
    with th.no_grad():
        policy.action_net.logits_net.weight.normal_(0, 2.0)
    obs = np.random.default_rng(0).normal(size=(20, 5)).astype(np.float32)
    actions, _ = policy.predict(obs, deterministic=True)
    with th.no_grad():
        logits = policy.action_net(policy.mlp_extractor.forward_actor(th.as_tensor(obs)))
    idx = logits.argmax(-1).numpy()
    loc = policy.action_net.loc.detach().numpy()
    expected = np.clip(np.take_along_axis(loc[None].repeat(20, 0), idx[..., None], -1)[..., 0], -0.5, 0.5)
    np.testing.assert_allclose(actions, expected, rtol=0, atol=1e-7)
    assert np.any(np.abs(actions) == 0.5)  # some argmax particles lie outside and were clipped


@pytest.mark.parametrize("algo", [PPO, A2C])
@pytest.mark.parametrize("env_id", ["Pendulum-v1", "HalfCheetahBulletEnv-v0"])
def test_alias_runs_on_real_envs(algo: type, env_id: str) -> None:
    kwargs = dict(n_steps=32, batch_size=32) if algo is PPO else dict(n_steps=8)
    model = algo("PFPNMlpPolicy", env_id, policy_kwargs=dict(n_particles=5, resample_interval=32), seed=0, **kwargs)
    assert isinstance(model.policy, PFPNActorCriticPolicy)
    model.learn(96)
    obs = model.env.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1, *model.action_space.shape)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


@pytest.mark.parametrize("algo", [PPO, A2C])
def test_policy_class_works_directly(algo: type) -> None:
    model = algo(PFPNActorCriticPolicy, "Pendulum-v1", n_steps=16, **({"batch_size": 16} if algo is PPO else {}))
    model.learn(32)
    assert type(model.policy) is PFPNActorCriticPolicy


def test_cnn_policy_on_image_observations() -> None:
    env = FakeImageEnv(screen_height=36, screen_width=36, n_channels=1, discrete=False)
    model = PPO("PFPNCnnPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0)
    assert isinstance(model.policy, PFPNActorCriticCnnPolicy)
    model.learn(32)
    assert model.predict(env.observation_space.sample())[0].shape == env.action_space.shape


def test_multi_input_policy_on_dict_observations() -> None:
    env = SimpleMultiObsEnv(random_start=False, discrete_actions=False)
    model = A2C("PFPNMultiInputPolicy", env, n_steps=8, seed=0)
    assert isinstance(model.policy, PFPNMultiInputActorCriticPolicy)
    model.learn(32)
    assert model.predict(env.observation_space.sample())[0].shape == (4,)


def test_registration_only_adds() -> None:
    for algo in (PPO, A2C):
        assert algo.policy_aliases["MlpPolicy"].__name__ == "ActorCriticPolicy"
        for name, cls in ON_POLICY_ALIASES.items():
            assert algo.policy_aliases[name] is cls
    sb3_pfpn.register()  # idempotent

    class Child(PPO):
        policy_aliases = {"PFPNMlpPolicy": PPO.policy_aliases["MlpPolicy"]}  # noqa: RUF012

    with pytest.warns(UserWarning, match="leaves it"):
        add_policy_aliases(Child, ON_POLICY_ALIASES)
    assert Child.policy_aliases["PFPNMlpPolicy"] is PPO.policy_aliases["MlpPolicy"]  # not replaced

    class GrandChild(Child):
        pass

    add_policy_aliases(GrandChild, {"Extra": PFPNActorCriticPolicy})
    assert "Extra" in GrandChild.policy_aliases and "Extra" not in Child.policy_aliases


def test_logger_callback_records_particle_statistics(tmp_path) -> None:
    model = PPO(
        "PFPNMlpPolicy", "Pendulum-v1", n_steps=32, batch_size=32, n_epochs=1, seed=0, policy_kwargs=dict(resample_interval=32)
    )
    with th.no_grad():
        model.policy.action_net.logits_net.bias[0] = -40.0
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(32 * 3, callback=PFPNLoggerCallback())
    rows = (tmp_path / "progress.csv").read_text().splitlines()
    header = rows[0].split(",")
    for key in ("train/dead_particles", "train/resampled", "train/resampled_total", "train/weight_entropy"):
        assert key in header
    last = dict(zip(header, rows[-1].split(","), strict=True))
    assert float(last["train/resampled_total"]) == 1.0
    assert 0.0 < float(last["train/weight_entropy"]) <= np.log(10) + 1e-6


def test_a_kept_distribution_does_not_follow_parameter_updates() -> None:
    """TRPO keeps the old distribution while it moves the parameters (``param.data = ...``)."""
    policy = make_policy(spaces.Box(-1.0, 1.0, (2,)))
    obs = th.randn(4, 5)
    with th.no_grad():
        old = policy.get_distribution(obs).distribution
    loc_before = old.loc.clone()
    policy.action_net.loc.data = policy.action_net.loc.data + 1.0
    with th.no_grad():
        policy.action_net.loc.add_(1.0)
    assert th.equal(old.loc, loc_before)


def test_every_algorithm_gets_its_aliases() -> None:
    from sb3_contrib import TQC, TRPO, CrossQ, RecurrentPPO
    from stable_baselines3 import DDPG, SAC, TD3

    expected = {
        SAC: "sb3_pfpn.sac.policies",
        TD3: "sb3_pfpn.td3.policies",
        DDPG: "sb3_pfpn.td3.policies",
        TQC: "sb3_pfpn.tqc.policies",
        CrossQ: "sb3_pfpn.crossq.policies",
        TRPO: "sb3_pfpn.common.policies",
        RecurrentPPO: "sb3_pfpn.ppo_recurrent.policies",
    }
    for algo, module in expected.items():
        assert algo.policy_aliases["PFPNMlpPolicy"].__module__ == module, algo
        originals = [v for k, v in algo.policy_aliases.items() if not k.startswith("PFPN")]
        assert originals and all(v.__module__.startswith(("stable_baselines3", "sb3_contrib")) for v in originals)
    assert RecurrentPPO.policy_aliases["PFPNMlpLstmPolicy"] is RecurrentPPO.policy_aliases["PFPNMlpPolicy"]
    assert "PFPNCnnPolicy" not in CrossQ.policy_aliases  # CrossQ itself has no Cnn policy


def test_logger_callback_warns_on_a_policy_without_particles() -> None:
    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=32, batch_size=32, n_epochs=1)
    with pytest.warns(UserWarning, match="no particle head"):
        model.learn(32, callback=PFPNLoggerCallback())
