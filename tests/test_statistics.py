"""The weight statistics count only states acted on while collecting inside ``learn()`` (docs/algorithms/pfpn.md):
``predict()`` and ``evaluate_policy`` outside it never change them, stochastic or not; and the
statistics are those of per-step updates although they are folded once per rollout."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_pfpn  # noqa: F401  (aliases)
from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import ParticleHead


def head_of(model: BaseAlgorithm) -> ParticleHead:
    policy = model.policy
    return policy.action_net if hasattr(policy, "action_net") else policy.actor.head  # type: ignore[return-value]


def snapshot(head: ParticleHead) -> tuple[int, th.Tensor, th.Tensor, float]:
    folded = head.statistics()
    return folded.acted_states, folded.weight_max, folded.weight_sum, float(head.n_acted)


@pytest.mark.parametrize("algo", [PPO, SAC, TD3])
def test_predict_and_evaluate_policy_leave_the_statistics_alone(algo: type[BaseAlgorithm]) -> None:
    kwargs = dict(n_steps=64, batch_size=32) if algo is PPO else dict(learning_starts=100, buffer_size=1000, batch_size=32)
    model = algo("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(resample_interval=10**6, net_arch=[16]), **kwargs)
    model.learn(150 if algo is not PPO else 128)
    head = head_of(model)
    acted, weight_max, weight_sum, n_acted = snapshot(head)
    assert head.resample_pending.item() == 1.0  # learn() ended with a gradient phase
    # SAC/TD3 act with the policy only after learning_starts (100): 50 acted states; PPO: 128
    assert acted == (128 if algo is PPO else 50) == n_acted
    obs = model.env.reset()
    for deterministic in (False, True):
        model.predict(obs, deterministic=deterministic)
        evaluate_policy(model, model.env, n_eval_episodes=1, deterministic=deterministic)
    after = snapshot(head)
    assert after[0] == acted and after[3] == n_acted
    assert th.equal(after[1], weight_max) and th.equal(after[2], weight_sum)
    assert head.resample_pending.item() == 1.0  # the armed resampling check was not used up
    model.learn(64, reset_num_timesteps=False)
    assert head.acted_states > 0  # learning again counts (the statistics reset if it resampled)


class EvaluateInside(BaseCallback):
    """Evaluates the policy (stochastically) from inside ``learn()``, as ``EvalCallback`` does."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[int] = []

    def _on_step(self) -> bool:
        if self.n_calls % 40 == 0:
            head = head_of(self.model)
            before = head.acted_states
            evaluate_policy(self.model, self.model.get_env(), n_eval_episodes=1, deterministic=False)
            self.seen.append(head.acted_states - before)
        return True


@pytest.mark.parametrize("algo", [PPO, SAC])
def test_evaluation_inside_learn_is_not_acting(algo: type[BaseAlgorithm]) -> None:
    kwargs = dict(n_steps=64, batch_size=32) if algo is PPO else dict(learning_starts=20, buffer_size=1000, batch_size=32)
    model = algo("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(resample_interval=10**6, net_arch=[16]), **kwargs)
    callback = EvaluateInside()
    model.learn(128, callback=callback)
    assert callback.seen and set(callback.seen) == {0}


class PerStepStatistics(BaseCallback):
    """Recompute the statistics with per-step updates from the rollout buffer's observations."""

    def __init__(self) -> None:
        super().__init__()
        self.expected: tuple[th.Tensor, th.Tensor] | None = None

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buf = self.model.rollout_buffer
        head = self.model.policy.action_net
        obs = th.as_tensor(buf.observations.swapaxes(0, 1).reshape(-1, *buf.obs_shape))
        with th.no_grad():
            latent = self.model.policy.mlp_extractor.forward_actor(self.model.policy.extract_features(obs))
            w = ParticleMixture(head(latent), head.loc, head.std).weights
        w_max, w_sum = th.zeros_like(w[0]), th.zeros_like(w[0])
        for step in w:  # the per-step rule
            w_max, w_sum = th.maximum(w_max, step), w_sum + step
        self.expected = (w_max, w_sum)


def test_batched_fold_equals_per_step_statistics() -> None:
    model = PPO("PFPNMlpPolicy", "Pendulum-v1", n_steps=128, batch_size=64, seed=0, policy_kwargs=dict(resample=False))
    callback = PerStepStatistics()
    model.learn(128, callback=callback)
    assert callback.expected is not None
    head = model.policy.action_net
    np.testing.assert_allclose(head.weight_max.numpy(), callback.expected[0].numpy(), rtol=1e-6)
    np.testing.assert_allclose(head.weight_sum.numpy(), callback.expected[1].numpy(), rtol=1e-5)
    assert head.acted_states == 128 == int(head.n_acted)


def test_every_state_dict_entry_is_floating() -> None:
    for algo in (PPO, SAC, TD3):
        model = algo("PFPNMlpPolicy", "Pendulum-v1", seed=0)
        for name, tensor in model.policy.state_dict().items():
            assert tensor.is_floating_point(), name
        # generic tooling: randomise every parameter through SB3's get/set_parameters
        params = model.get_parameters()
        params["policy"] = {k: th.rand_like(v) for k, v in params["policy"].items()}
        model.set_parameters(params)


def test_action_spread_is_the_mixture_std_at_the_acted_states() -> None:
    """``action_spread`` (logged as ``train/action_spread``) is the mean over acted states and
    dimensions of the mixture's own std, ParticleMixture.variance ** 0.5; squashed heads have none."""
    model = PPO("PFPNMlpPolicy", "Pendulum-v1", seed=0, policy_kwargs=dict(logits_gain=1.0))
    head = model.policy.action_net
    logits = th.randn(50, 1, 10, generator=th.Generator().manual_seed(0)) * 2
    head.update_statistics(th.softmax(logits, -1))
    expected = ParticleMixture(logits, head.loc.detach(), head.std.detach()).variance.sqrt().mean()
    stats = head.pop_log_stats()
    assert stats["action_spread"] == pytest.approx(float(expected), rel=1e-5)
    assert np.isnan(head.pop_log_stats()["action_spread"])  # reset: no acted state since
    sac_head = SAC("PFPNMlpPolicy", "Pendulum-v1", seed=0).actor.head
    sac_head.update_statistics(th.full((3, 1, 10), 0.1))
    assert "action_spread" not in sac_head.pop_log_stats()


@pytest.mark.parametrize("squashed", [True, False])
def test_gradient_phase_folds_only_on_policy_heads(squashed: bool) -> None:
    """At ``train_freq=1`` a squashed (off-policy) head keeps acted states queued across gradient
    phases (a fold per step costs a dozen tensor ops); an unsquashed one folds once per rollout,
    while its particles are still those the states were acted with. ``statistics()`` sees the same numbers."""
    head = ParticleHead(4, np.zeros((2, 3)), np.ones((2, 3)), squashed=squashed)
    logits = th.randn(5, 2, 3)
    with head.tracking():
        head.observe(ParticleMixture(logits, head.loc, head.std, squash=squashed))
    head.mark_gradient_phase()
    assert head.queued_states == (5 if squashed else 0)
    assert head.resample_pending.item() == 1.0  # the buffer follows its Python mirror when read
    if squashed:  # a plain attribute read has no side effect: the buffer lags and the queue stays
        assert float(head.weight_max.sum()) == 0.0 and head.queued_states == 5
    th.testing.assert_close(head.statistics().weight_max, th.softmax(logits, -1).amax(0))  # statistics() folds
    assert not head.queued_states and int(head.n_acted) == 5
    assert head.maybe_resample() is None and head.resample_pending.item() == 0.0
    head.mark_gradient_phase()
    assert head.state_dict()["resample_pending"].item() == 1.0  # and when saved


def test_acted_state_weights_of_another_layout_are_refused() -> None:
    """Weights that are not ``(*batch, m, n)`` for the head (e.g. transposed particle-major ones) are
    refused with the expected layout, not reshaped into the wrong particles; nothing is counted."""
    head = ParticleHead(4, np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"must be \(\*batch, 2, 3\) for this head, got \(5, 3, 2\)"):
        head.update_statistics(th.full((5, 3, 2), 1 / 3))
    with head.tracking(), pytest.raises(ValueError, match=r"got \(3, 2, 5\)"):
        head.observe_logits(th.zeros(3, 2, 5))
    assert head.acted_states == 0 and head.queued_states == 0
    head.update_statistics(th.full((4, 5, 2, 3), 1 / 3))  # any batch shape in front
    assert head.acted_states == 20 and int(head.n_acted) == 20


def test_weight_entropy_per_dimension_and_top_weight_share_on_hand_weights() -> None:
    """``weight_entropy_d<i>`` is dimension i's mean weight entropy, ``weight_entropy`` their sum, and
    ``top_weight_share`` the share of (state, dimension) pairs whose top weight exceeds 0.9."""
    model = PPO("PFPNMlpPolicy", "MountainCarContinuous-v0", seed=0)  # m = 1: build a 2-D head by hand below
    head = type(model.policy.action_net)(8, np.zeros((2, 4)), np.full((2, 4), 0.5))
    uniform, peaked = th.full((4,), 0.25), th.tensor([0.94, 0.02, 0.02, 0.02])
    # state 0: (uniform, peaked); state 1: (peaked, peaked)
    weights = th.stack([th.stack([uniform, peaked]), th.stack([peaked, peaked])])
    head.update_statistics(weights)
    h_uniform, h_peaked = float(th.special.entr(uniform).sum()), float(th.special.entr(peaked).sum())
    stats = head.pop_log_stats()
    assert stats["weight_entropy_d0"] == pytest.approx((h_uniform + h_peaked) / 2, rel=1e-6)
    assert stats["weight_entropy_d1"] == pytest.approx(h_peaked, rel=1e-6)
    assert stats["weight_entropy"] == pytest.approx(stats["weight_entropy_d0"] + stats["weight_entropy_d1"], rel=1e-6)
    assert stats["top_weight_share"] == pytest.approx(3 / 4)
    again = head.pop_log_stats()  # reset: no acted state since
    assert np.isnan(again["top_weight_share"]) and np.isnan(again["weight_entropy_d1"])


class HelperActingPPO(PPO):
    """A user's PPO subclass whose collect_rollouts acts through a helper method (``_act``)."""

    def _act(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        return self.policy(obs)

    def collect_rollouts(self, env: Any, callback: Any, rollout_buffer: Any, n_rollout_steps: int) -> bool:
        from stable_baselines3.common.utils import obs_as_tensor

        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        for _ in range(n_rollout_steps):
            with th.no_grad():
                actions, values, log_probs = self._act(obs_as_tensor(self._last_obs, self.device))
            clipped = np.clip(actions.numpy(), self.action_space.low, self.action_space.high)
            new_obs, rewards, dones, _ = env.step(clipped)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            rollout_buffer.add(self._last_obs, actions.numpy(), rewards, self._last_episode_starts, values, log_probs)
            self._last_obs, self._last_episode_starts = new_obs, dones
        with th.no_grad():
            values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.on_rollout_end()
        return True


def test_a_collection_that_counts_no_acted_state_warns_once_naming_the_fix() -> None:
    from sb3_pfpn.common.particle_head import NOT_COUNTED

    model = HelperActingPPO("PFPNMlpPolicy", "Pendulum-v1", n_steps=32, batch_size=32, n_epochs=1, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(32 * 4)
    said = [w for w in caught if str(w.message) == NOT_COUNTED]
    assert len(said) == 1 and "head.tracking()" in NOT_COUNTED and "resample=False" in NOT_COUNTED
    assert model.policy.action_net.acted_states == 0
    # the stock loop counts its states and says nothing; so does a helper loop with resample=False
    for algo, kwargs in ((PPO, {}), (HelperActingPPO, {"policy_kwargs": {"resample": False}})):
        quiet = algo("PFPNMlpPolicy", "Pendulum-v1", n_steps=32, batch_size=32, n_epochs=1, seed=0, **kwargs)
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message="sb3_pfpn: two gradient phases")
            quiet.learn(32 * 4)
        assert (quiet.policy.action_net.acted_states > 0) == (algo is PPO)
    sac = SAC("PFPNMlpPolicy", "Pendulum-v1", learning_starts=16, seed=0)  # random actions before learning_starts
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="sb3_pfpn: two gradient phases")
        sac.learn(40)
    assert sac.actor.head.acted_states > 0
