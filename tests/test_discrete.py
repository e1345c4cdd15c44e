"""The DISCRETE baseline: fixed uniform bins per dimension, for PPO and A2C."""

from __future__ import annotations

import json
import textwrap
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C, PPO, SAC

import sb3_pfpn  # noqa: F401
from sb3_pfpn.common.discrete import DiscretizedActorCriticPolicy, DiscretizedDistribution, uniform_bins


def _policy(action_space: spaces.Box, **kwargs: object) -> DiscretizedActorCriticPolicy:
    obs_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    return DiscretizedActorCriticPolicy(obs_space, action_space, lambda _: 3e-4, **kwargs)


def test_bins_cover_the_bounds_uniformly() -> None:
    box = spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32))
    policy = _policy(box, n_bins=5)
    bins = policy.bins
    assert bins.shape == (2, 5)
    np.testing.assert_allclose(bins[:, 0], box.low)
    np.testing.assert_allclose(bins[:, -1], box.high)
    np.testing.assert_allclose(bins[0], [-2, -1, 0, 1, 2])
    np.testing.assert_allclose(np.diff(bins, axis=1), np.array([[1.0] * 4, [0.25] * 4]))
    # action_range overrides the bounds
    ranged = _policy(spaces.Box(-np.inf, np.inf, (1,), np.float32), n_bins=3, action_range=(-0.5, 0.5))
    np.testing.assert_allclose(ranged.bins, [[-0.5, 0.0, 0.5]])


def test_distribution_matches_a_categorical_per_dimension() -> None:
    low, high, n = np.array([-1.0, 0.0]), np.array([1.0, 2.0]), 4
    dist = DiscretizedDistribution(low, high, n)
    logits = th.randn(6, 2 * n, generator=th.Generator().manual_seed(0))
    dist.proba_distribution(logits)
    bins = th.as_tensor(uniform_bins(low, high, n), dtype=th.float32)
    actions = dist.sample()
    # samples are bin values, dimension by dimension
    for j in range(2):
        assert th.isin(actions[:, j], bins[j]).all()
    idx = dist.actions_to_bins(actions)
    expected = sum(th.log_softmax(logits[:, j * n : (j + 1) * n], -1).gather(1, idx[:, [j]])[:, 0] for j in range(2))
    th.testing.assert_close(dist.log_prob(actions), expected)
    entropy = sum(th.distributions.Categorical(logits=logits[:, j * n : (j + 1) * n]).entropy() for j in range(2))
    th.testing.assert_close(dist.entropy(), entropy)
    mode_idx = th.stack([logits[:, j * n : (j + 1) * n].argmax(-1) for j in range(2)], 1)
    th.testing.assert_close(dist.mode(), dist.bins_to_actions(mode_idx))
    # an action near a bin reads as that bin; one beyond the bounds as the end bin
    near = bins[:, 1] + th.tensor([0.1, -0.2])
    far = th.tensor([5.0, -5.0])
    th.testing.assert_close(dist.actions_to_bins(th.stack([near, far])), th.tensor([[1, 1], [n - 1, 0]]))


@pytest.mark.parametrize("algo", [PPO, A2C])
def test_stored_actions_map_back_to_their_bins(algo: type[PPO] | type[A2C]) -> None:
    """After a real rollout, every stored action is a bin value and scores its stored log-prob."""
    model = algo("DiscretizedMlpPolicy", "Pendulum-v1", n_steps=64, seed=0, policy_kwargs=dict(n_bins=7))
    if algo is PPO:
        model.batch_size = 32
    model.learn(64)  # one collection (and one update, after which the buffer keeps the rollout)
    buffer = model.rollout_buffer
    actions = th.as_tensor(buffer.actions.reshape(-1, 1))
    bins = th.as_tensor(model.policy.bins, dtype=th.float32)
    assert th.isin(actions[:, 0], bins[0]).all()
    # a fresh model with the collection-time weights scores the stored actions as at collection time
    replay = algo("DiscretizedMlpPolicy", "Pendulum-v1", n_steps=64, seed=0, policy_kwargs=dict(n_bins=7))
    replay.learn(0)
    obs = th.as_tensor(buffer.observations.reshape(-1, 3))
    _, log_prob, _ = replay.policy.evaluate_actions(obs, actions)
    th.testing.assert_close(log_prob, th.as_tensor(buffer.log_probs.reshape(-1)), atol=1e-5, rtol=1e-5)


LOADER = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from stable_baselines3 import PPO
    model = PPO.load(sys.argv[1])
    obs = np.array(json.loads(sys.argv[2]), dtype=np.float32)
    print(json.dumps({
        "policy": type(model.policy).__name__,
        "n_bins": model.policy.n_bins,
        "actions": model.predict(obs, deterministic=True)[0].tolist(),
    }))
    """
)


def test_save_load_in_a_fresh_process(tmp_path: Path, fresh_python: Callable[..., dict]) -> None:
    model = PPO("DiscretizedMlpPolicy", "Pendulum-v1", n_steps=64, batch_size=32, seed=1, policy_kwargs=dict(n_bins=9))
    model.learn(128)
    model.save(tmp_path / "discrete")
    obs = np.random.default_rng(0).normal(size=(8, 3)).astype(np.float32)
    loaded = fresh_python(LOADER, str(tmp_path / "discrete.zip"), json.dumps(obs.tolist()))
    assert loaded["policy"] == "DiscretizedActorCriticPolicy"
    assert loaded["n_bins"] == 9
    np.testing.assert_allclose(loaded["actions"], model.predict(obs, deterministic=True)[0], atol=1e-6)


def test_aliases_only_where_they_work() -> None:
    for algo in (PPO, A2C):
        assert algo.policy_aliases["DiscretizedMlpPolicy"] is DiscretizedActorCriticPolicy
    assert "DiscretizedMlpPolicy" not in SAC.policy_aliases


@pytest.mark.parametrize("n_bins", [1, 0, 2.5, True])
def test_bad_bin_counts(n_bins: object) -> None:
    with pytest.raises(ValueError, match="n_bins must be an integer >= 2"):
        _policy(spaces.Box(-1.0, 1.0, (2,), np.float32), n_bins=n_bins)


def test_bad_spaces_and_options() -> None:
    with pytest.raises(TypeError, match=r"Discretized policies need a continuous spaces\.Box"):
        _policy(spaces.Discrete(3))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"not finite.*action_range"):
        _policy(spaces.Box(-np.inf, np.inf, (2,), np.float32))
    with pytest.raises(TypeError, match="log_std_init"):
        _policy(spaces.Box(-1.0, 1.0, (2,), np.float32), log_std_init=-1.0)
    with pytest.raises(TypeError, match="did you mean 'n_bins'"):
        _policy(spaces.Box(-1.0, 1.0, (2,), np.float32), n_bin=5)
    with pytest.raises(ValueError, match="use_sde"):
        PPO("DiscretizedMlpPolicy", gym.make("Pendulum-v1"), use_sde=True)
