"""The 2-D continuous puddle world (Boyan & Moore 1995; Sutton 1996), as used by Silver et al. 2014.

State ``(x, y)`` in ``[0, 1]^2``, start drawn uniformly (away from the goal), goal where
``x + y >= 1.9`` (the top-right corner). Actions are displacements in ``[-0.05, 0.05]^2``
with Gaussian noise of std 0.01. Reward -1 per step, minus ``400 * depth`` inside either
puddle (two capsules of radius 0.1 around the segments (0.1, 0.75)-(0.45, 0.75) and
(0.45, 0.4)-(0.45, 0.8)). The paper gives no further details; these are the classic ones.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["PuddleWorldEnv"]

PUDDLES = (((0.1, 0.75), (0.45, 0.75)), ((0.45, 0.4), (0.45, 0.8)))
RADIUS = 0.1


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


class PuddleWorldEnv(gym.Env):
    """Continuous puddle world.

    :param step_size: largest displacement per step and dimension
    :param noise: std of the Gaussian noise added to the displacement
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, step_size: float = 0.05, noise: float = 0.01) -> None:
        self.step_size, self.noise = step_size, noise
        self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-step_size, step_size, shape=(2,), dtype=np.float32)
        self.state = np.zeros(2)

    def puddle_penalty(self, p: np.ndarray) -> float:
        """``400 * depth`` summed over the puddles (0 outside)."""
        return sum(400.0 * max(0.0, RADIUS - _segment_distance(p, np.array(a), np.array(b))) for a, b in PUDDLES)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        while True:
            self.state = self.np_random.uniform(0.0, 1.0, size=2)
            if self.state.sum() < 1.9:
                return self.state.astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        move = np.clip(np.asarray(action, dtype=np.float64), -self.step_size, self.step_size)
        self.state = np.clip(self.state + move + self.np_random.normal(0.0, self.noise, size=2), 0.0, 1.0)
        reward = -1.0 - self.puddle_penalty(self.state)
        terminated = bool(self.state.sum() >= 1.9)
        return self.state.astype(np.float32), reward, terminated, False, {}
