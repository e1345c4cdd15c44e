"""Box action spaces of any shape (spec: SB3 flattens them to m = prod(shape) and reshapes on the
way out): every algorithm learns, predicts in the Box's shape, and saves/loads."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import TQC, TRPO
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

import sb3_pfpn  # noqa: F401  (aliases)
from sb3_pfpn.common.discrete import DiscretizedActorCriticPolicy

SHAPE = (2, 2)


class MatrixActionEnv(gym.Env):
    """Observations in R^3, actions a 2x2 matrix in [-1, 1]; reward -|a - target|^2, 20 steps."""

    observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, SHAPE, np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.uniform(-1, 1, 3).astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        assert action.shape == SHAPE, action.shape
        self.t += 1
        reward = -float(((action - np.array([[0.5, -0.5], [0.0, 0.25]])) ** 2).sum())
        return self.np_random.uniform(-1, 1, 3).astype(np.float32), reward, False, self.t >= 20, {}


OFF = dict(learning_starts=50, buffer_size=1000, batch_size=32)
CASES: list[tuple[type[BaseAlgorithm], dict[str, Any]]] = [
    (PPO, dict(n_steps=64, batch_size=32, n_epochs=1)),
    (A2C, dict(n_steps=8)),
    (TRPO, dict(n_steps=64, batch_size=32)),
    (SAC, OFF),
    (TD3, OFF),
    (DDPG, OFF),
    (TQC, OFF),
]


@pytest.mark.parametrize(("algo", "kwargs"), CASES, ids=[c[0].__name__ for c in CASES])
def test_every_algorithm_acts_in_the_box_shape(algo: type[BaseAlgorithm], kwargs: dict, tmp_path: Path) -> None:
    model = algo("PFPNMlpPolicy", MatrixActionEnv(), seed=0, policy_kwargs=dict(n_particles=4, net_arch=[16]), **kwargs)
    model.learn(128)
    policy = model.policy
    head = policy.action_net if hasattr(policy, "action_net") else policy.actor.head
    assert head.action_dim == 4 and tuple(head.loc.shape) == (4, 4)
    obs = np.stack([MatrixActionEnv().reset(seed=s)[0] for s in range(5)])
    action, _ = model.predict(obs[0], deterministic=True)
    assert action.shape == SHAPE and model.action_space.contains(action)
    batch, _ = model.predict(obs, deterministic=True)
    assert batch.shape == (5, *SHAPE)
    assert model.predict(obs, deterministic=False)[0].shape == (5, *SHAPE)
    # the deterministic action is the highest-weight particle of each entry, in row-major order
    with th.no_grad():
        obs_t = th.as_tensor(obs[:1])
        if hasattr(policy, "action_net"):
            mixture = policy.get_distribution(obs_t).distribution
            expected = mixture.mode.numpy().reshape(SHAPE)
        else:
            expected = policy.actor.get_mixture(obs_t).mode.numpy().reshape(SHAPE)
            expected = policy.unscale_action(expected)
    np.testing.assert_allclose(batch[0], np.clip(expected, -1, 1), atol=1e-6)
    model.save(tmp_path / "m")
    loaded = algo.load(tmp_path / "m")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], batch)


def test_action_range_in_the_box_shape_places_particles_per_entry() -> None:
    low = np.array([[-0.5, -1.0], [0.0, -0.2]])
    high = np.array([[0.5, 1.0], [1.0, 0.2]])
    model = PPO("PFPNMlpPolicy", MatrixActionEnv(), policy_kwargs=dict(n_particles=3, action_range=(low, high)), n_steps=64)
    loc = model.policy.action_net.loc.detach().numpy()
    np.testing.assert_allclose(loc[:, 0], low.reshape(4), atol=1e-6)
    np.testing.assert_allclose(loc[:, -1], high.reshape(4), atol=1e-6)


def test_discretized_baseline_still_needs_a_1d_box() -> None:
    with pytest.raises(ValueError, match="1-D Box"):
        DiscretizedActorCriticPolicy(MatrixActionEnv.observation_space, MatrixActionEnv.action_space, lambda _: 3e-4)
