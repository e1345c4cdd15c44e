"""The exploration options of issue-style studies: ``entropy_bonus`` (what ``ent_coef`` rewards) and
``logits_bound`` (a floor on the weights' temperature), against their mathematics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC

import sb3_pfpn  # noqa: F401  (aliases)
from sb3_pfpn.export import deterministic_actor


def _ppo(**policy_kwargs: object) -> PPO:
    return PPO("PFPNMlpPolicy", "Pendulum-v1", n_steps=64, batch_size=32, seed=0, policy_kwargs=policy_kwargs)


def test_the_mixture_bonus_is_an_unbiased_entropy_estimate_whose_gradient_reaches_the_particles() -> None:
    model = _ppo(entropy_bonus="mixture", logits_gain=1.0)
    policy = model.policy
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(4)]))
    dist = policy.get_distribution(obs)
    mixture = dist.distribution
    th.manual_seed(0)
    with th.no_grad():  # the reference value: a large Monte-Carlo average of -log p over plain draws
        reference = -mixture.log_prob(mixture.sample((20_000,))).mean(0)
    estimates = th.stack([dist.entropy().detach() for _ in range(4000)]).mean(0)
    np.testing.assert_allclose(estimates.numpy(), reference.numpy(), atol=0.05)
    # its gradient reaches the particles' stds and means; the weight entropy's reaches neither
    head = policy.action_net
    dist.entropy().mean().backward()
    assert head.log_std.grad is not None and float(head.log_std.grad.abs().sum()) > 0
    assert head.loc.grad is not None and float(head.loc.grad.abs().sum()) > 0
    head.zero_grad()
    weights_only = _ppo(logits_gain=1.0).policy
    weights_only.get_distribution(obs).entropy().mean().backward()
    assert weights_only.action_net.log_std.grad is None or float(weights_only.action_net.log_std.grad.abs().sum()) == 0


def test_ppo_trains_with_the_mixture_bonus() -> None:
    model = PPO(
        "PFPNMlpPolicy",
        "Pendulum-v1",
        n_steps=64,
        batch_size=32,
        ent_coef=0.01,
        seed=0,
        policy_kwargs=dict(entropy_bonus="mixture"),
    )
    model.learn(128)
    assert np.isfinite(model.logger.name_to_value["train/entropy_loss"])


@pytest.mark.parametrize("bound", [0.5, 1.5])
def test_the_logits_bound_caps_the_top_weight(bound: float, tmp_path: Path) -> None:
    model = _ppo(logits_bound=bound)
    head = model.policy.action_net
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(64)]))
    n = head.n_particles
    cap = math.exp(2 * bound) / (math.exp(2 * bound) + n - 1)
    with th.no_grad():  # logits that would put all the weight on particle 3 in every state
        head.logits_net.weight.zero_()
        head.logits_net.bias.fill_(-1000.0)[3] = 1000.0
        weights = model.policy.get_distribution(obs).distribution.weights
        assert float(weights[..., 3].min()) == pytest.approx(cap, rel=1e-5)  # the cap, exactly
        head.logits_net.weight.normal_(0.0, 1000.0)  # and any other huge logits stay under it
        assert float(model.policy.get_distribution(obs).distribution.weights.max()) <= cap + 1e-6
    # the exported actor bounds its logits as the head does
    expected, _ = model.predict(obs.numpy(), deterministic=True)
    np.testing.assert_array_equal(deterministic_actor(model)(obs).numpy(), expected)
    # PPO trains through the bound (its backward needs tanh's output untouched)
    model.learn(128)
    assert np.isfinite(model.logger.name_to_value["train/loss"])
    # saved and loaded with the option
    model.save(tmp_path / "m")
    assert PPO.load(tmp_path / "m").policy.action_net.logits_bound == bound


def test_bad_exploration_options_are_refused_naming_the_fix() -> None:
    with pytest.raises(ValueError, match="entropy_bonus must be one of"):
        _ppo(entropy_bonus="gaussian")
    with pytest.raises(ValueError, match="logits_bound must be None"):
        _ppo(logits_bound=-1.0)
    with pytest.raises(ValueError, match="Drop entropy_bonus"):
        SAC("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(entropy_bonus="mixture"))


def test_ordinal_logits_are_tang_and_agrawals_formula_and_a_softmax_over_cumulated_logits() -> None:
    from sb3_pfpn.common.particle_layout import ordinal_logits

    raw = th.randn(4, 3, 7, dtype=th.float64) * 3
    s = th.sigmoid(raw)
    n = raw.shape[-1]
    by_hand = th.stack([th.log(s[..., : j + 1]).sum(-1) + th.log(1 - s[..., j + 1 :]).sum(-1) for j in range(n)], dim=-1)
    np.testing.assert_allclose(ordinal_logits(raw).numpy(), by_hand.numpy(), rtol=1e-10, atol=1e-10)
    # the same weights as a softmax over the cumulated raw logits: neighbours' log-ratio is one raw logit
    np.testing.assert_allclose(
        th.softmax(ordinal_logits(raw), -1).numpy(),
        th.softmax(th.cat([th.zeros_like(raw[..., :1]), raw[..., 1:].cumsum(-1)], -1), -1).numpy(),
        rtol=1e-9,
    )
    # zero raw logits: uniform weights, as with the plain softmax; the particle-major axis gives the same
    np.testing.assert_allclose(th.softmax(ordinal_logits(th.zeros(2, 5)), -1).numpy(), np.full((2, 5), 0.2))
    np.testing.assert_allclose(
        ordinal_logits(raw.permute(2, 1, 0), dim=0).permute(2, 1, 0).numpy(), ordinal_logits(raw).numpy(), rtol=1e-12
    )


def test_ordinal_pfpn_acts_trains_exports_and_saves_with_its_rule(tmp_path: Path) -> None:
    bounded = _ppo(ordinal=True, resample=False, logits_bound=2.0)  # both logits rules train together
    bounded.learn(128)
    assert np.isfinite(bounded.logger.name_to_value["train/loss"])
    model = _ppo(ordinal=True, resample=False, logits_gain=1.0)
    head = model.policy.action_net
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(16)]))
    with th.no_grad():
        latent = model.policy.mlp_extractor.forward_actor(model.policy.extract_features(obs))
        raw = head.logits_net(latent).view(-1, head.action_dim, head.n_particles)
        weights = model.policy.get_distribution(obs).distribution.weights
    expected = th.softmax(th.cat([th.zeros_like(raw[..., :1]), raw[..., 1:].cumsum(-1)], -1), -1)
    np.testing.assert_allclose(weights.numpy(), expected.numpy(), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(
        head.particle_major_logits(latent).detach().permute(2, 1, 0).numpy(),
        head(latent).detach().numpy(),
        rtol=1e-5,
        atol=1e-5,
    )
    model.learn(128)
    assert np.isfinite(model.logger.name_to_value["train/loss"])
    actions, _ = model.predict(obs.numpy(), deterministic=True)
    np.testing.assert_array_equal(deterministic_actor(model)(obs).numpy(), actions)
    model.save(tmp_path / "m")
    loaded = PPO.load(tmp_path / "m")
    assert loaded.policy.action_net.ordinal is True
    np.testing.assert_array_equal(loaded.predict(obs.numpy(), deterministic=True)[0], actions)


def test_ordinal_discrete_trains_and_saves_with_its_rule(tmp_path: Path) -> None:
    model = PPO("DiscretizedMlpPolicy", "Pendulum-v1", n_steps=64, batch_size=32, seed=0, policy_kwargs=dict(ordinal=True))
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(8)]))
    dist = model.policy.get_distribution(obs)
    with th.no_grad():
        latent = model.policy.mlp_extractor.forward_actor(model.policy.extract_features(obs))
        raw = model.policy.action_net(latent).view(-1, 1, dist.n_bins)
    expected = th.softmax(th.cat([th.zeros_like(raw[..., :1]), raw[..., 1:].cumsum(-1)], -1), -1)
    np.testing.assert_allclose(dist.distribution.probs.detach().numpy(), expected.numpy(), rtol=1e-5, atol=1e-7)
    model.learn(128)
    model.save(tmp_path / "d")
    assert PPO.load(tmp_path / "d").policy.ordinal is True
    with pytest.raises(ValueError, match="ordinal must be True or False"):
        PPO("DiscretizedMlpPolicy", "Pendulum-v1", policy_kwargs=dict(ordinal="yes"))


def test_ordinal_with_resampling_is_refused_naming_the_fix() -> None:
    with pytest.raises(ValueError, match="Pass resample=False with ordinal=True"):
        _ppo(ordinal=True)
    with pytest.raises(ValueError, match="ordinal must be True or False"):
        _ppo(ordinal=1, resample=False)


def test_ordinal_sac_actor_trains_on_the_fused_path_and_exports() -> None:
    model = SAC(
        "PFPNMlpPolicy",
        "Pendulum-v1",
        learning_starts=0,
        batch_size=32,
        seed=0,
        policy_kwargs=dict(ordinal=True, resample=False, net_arch=[32, 32]),
    )
    model.learn(64)
    assert np.isfinite(model.logger.name_to_value["train/actor_loss"])
    obs = np.stack([model.observation_space.sample() for _ in range(8)])
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(deterministic_actor(model)(th.as_tensor(obs)).numpy(), actions, atol=1e-6)
