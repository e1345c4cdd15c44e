"""The continuous quadratic bandit of Silver et al. 2014, section 5.1.

One step per episode: the agent picks ``a`` in ``R^m`` and pays ``(a - a*)^T C (a - a*)``
(reward = -cost). ``a* = [4, ..., 4]``; ``C`` is positive definite with eigenvalues drawn
from {0.1, 1}. The paper does not say how ``C`` is built: here a random rotation of a
diagonal of random {0.1, 1} entries (``rotate=False`` keeps it diagonal, equivalent up to
rotation). The action space is bounded (SB3 needs finite bounds): ``[-10, 10]^m``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["ContinuousBanditEnv"]


class ContinuousBanditEnv(gym.Env):
    """One-step quadratic bandit.

    :param m: action dimension
    :param target: the optimal action's value in every dimension (``a*``)
    :param bound: actions lie in ``[-bound, bound]^m``
    :param problem_seed: seed of the problem itself (``C``), independent of the episode seed
    :param rotate: rotate the diagonal eigenvalue matrix by a random orthogonal matrix
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, m: int = 10, target: float = 4.0, bound: float = 10.0, problem_seed: int = 0, rotate: bool = True):
        if m < 1:
            raise ValueError(f"m must be >= 1, got {m}")
        rng = np.random.default_rng(problem_seed)
        eig = rng.choice([0.1, 1.0], size=m)
        if rotate:
            q, _ = np.linalg.qr(rng.normal(size=(m, m)))
            self.C = q @ np.diag(eig) @ q.T
        else:
            self.C = np.diag(eig)
        self.eigenvalues = eig
        self.a_star = np.full(m, target, dtype=np.float64)
        self.observation_space = spaces.Box(0.0, 2.0, shape=(1,), dtype=np.float32)  # a constant state, always 1
        self.action_space = spaces.Box(-bound, bound, shape=(m,), dtype=np.float32)

    def cost(self, action: np.ndarray) -> float:
        """``(a - a*)^T C (a - a*)`` of one action ``(m,)``."""
        d = np.asarray(action, dtype=np.float64) - self.a_star
        return float(d @ self.C @ d)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.ones(1, dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        cost = self.cost(action)
        return np.ones(1, dtype=np.float32), -cost, True, False, {"cost": cost}
