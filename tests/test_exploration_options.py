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
