"""The multi-goal point-mass toys of the PFPN reference implementation.

The reference repository (github xupei0610/PFPN, commit fc21ec1, ``envs/multi_goal/``)
registers ``TwoDimensionBandit-v0`` and ``OneDimensionBandit-v0`` and trains PPO on them
(``settings/multigoal/``). Read from there:

- 2-D (``sb3_pfpn/MultiGoal-v0``): position in ``[-1, 1]^2``, start at the origin; the action
  is a displacement, clipped to ``[-1, 1]^2``; the new position is clipped to ``[-1, 1]^2``.
  Four goals at ``(+-0.5, +-0.5)``; cost = Euclidean distance to the nearest goal, reward =
  ``-cost``; the episode terminates when ``cost < 0.1``, and is cut after 10 steps.
- 1-D (``sb3_pfpn/MultiGoal1D-v0``): position in ``[-1, 1]``, start at 0, goals at ``-0.25``
  and ``0.75``; cost = the *squared* distance to the nearest goal, and the same test
  ``cost < 0.1`` ends the episode, i.e. within ``sqrt(0.1) ~ 0.316`` of a goal (the
  reference's numbers, kept: the near goal is then reached by any first action in
  about ``(-0.566, 0.066)``).

Both start exactly at the origin (the reference's ``noise`` is 0; ``noise`` > 0 adds Gaussian
noise of that std to the start and to every move, as there). Deviations: gymnasium API
(``terminated`` / ``truncated``, seeding through ``reset``), float32 observations, and an
``info`` dict naming the nearest goal (``goal``), its ``cost`` and whether it was reached
(``is_success``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["GOALS_1D", "GOALS_2D", "MultiGoalEnv"]

#: The reference's four 2-D goals, ``(4, 2)``.
GOALS_2D = ((0.5, 0.5), (-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5))
#: The reference's two 1-D goals, ``(2, 1)``.
GOALS_1D = ((-0.25,), (0.75,))


class MultiGoalEnv(gym.Env):
    """Point mass in ``[-1, 1]^d`` that should reach any one of several goals.

    :param goals: goal positions, ``(k, d)``, inside ``[-1, 1]^d``; the default is the
        reference's four 2-D goals
    :param squared: cost = squared distance to the nearest goal (the reference's 1-D toy)
        instead of the distance (its 2-D toy)
    :param threshold: the episode terminates when ``cost < threshold`` (0.1 in both toys)
    :param noise: std of the Gaussian noise added to the start and to every move (0 in the reference)
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        goals: tuple[tuple[float, ...], ...] | np.ndarray = GOALS_2D,
        squared: bool = False,
        threshold: float = 0.1,
        noise: float = 0.0,
    ) -> None:
        self.goals = np.asarray(goals, dtype=np.float64)
        if self.goals.ndim != 2 or len(self.goals) < 1 or np.any(np.abs(self.goals) > 1.0):
            raise ValueError(f"goals must be a (k, d) array with k >= 1 inside [-1, 1]^d, got {goals!r}")
        if threshold <= 0.0 or noise < 0.0:
            raise ValueError(f"threshold must be > 0 and noise >= 0, got threshold={threshold}, noise={noise}")
        self.squared, self.threshold, self.noise = bool(squared), float(threshold), float(noise)
        dim = self.goals.shape[1]
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        self.position = np.zeros(dim)

    def costs(self, position: np.ndarray) -> np.ndarray:
        """Cost of every goal at ``position``.

        :param position: ``(..., d)``
        :return: ``(..., k)``, the distance (squared when ``squared``) to each goal
        """
        sq = ((np.asarray(position, dtype=np.float64)[..., None, :] - self.goals) ** 2).sum(axis=-1)
        return sq if self.squared else np.sqrt(sq)

    def _info(self) -> dict[str, Any]:
        costs = self.costs(self.position)
        goal = int(np.argmin(costs))
        return {"goal": goal, "cost": float(costs[goal]), "is_success": bool(costs[goal] < self.threshold)}

    def _noise(self) -> np.ndarray:
        if not self.noise:
            return np.zeros(self.position.shape)
        return self.noise * self.np_random.standard_normal(self.position.shape)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start at the origin (plus noise when ``noise`` > 0).

        :param seed: seeds the noise generator
        :param options: unused
        :return: the position ``(d,)`` as float32 and the info dict
        """
        super().reset(seed=seed)
        self.position = np.clip(np.zeros(self.goals.shape[1]) + self._noise(), -1.0, 1.0)
        return self.position.astype(np.float32), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Move by the clipped action, clip the position, pay the nearest goal's cost.

        :param action: displacement ``(d,)``, clipped to ``[-1, 1]^d``
        :return: position ``(d,)``, ``-cost``, whether ``cost < threshold``, ``False`` (the time
            limit is the registration's ``max_episode_steps``), info
        """
        move = np.clip(np.asarray(action, dtype=np.float64).reshape(self.position.shape), -1.0, 1.0)
        self.position = np.clip(self.position + move + self._noise(), -1.0, 1.0)
        info = self._info()
        return self.position.astype(np.float32), -info["cost"], info["is_success"], False, info
