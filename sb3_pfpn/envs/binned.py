"""``BinnedActions``: a Box-action env seen through ``MultiDiscrete`` bin indices.

SB3's own ``MlpPolicy`` on such an env is a per-dimension categorical policy (SB3's
``MultiCategoricalDistribution``) over the same bins the DISCRETE baseline uses
(:func:`~sb3_pfpn.common.discrete.uniform_bins`): the reference point that tells whether our
DISCRETE policy behaves as a stock categorical policy would.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_pfpn.common.discrete import uniform_bins

__all__ = ["BinnedActions"]


class BinnedActions(gym.ActionWrapper):
    """Actions ``MultiDiscrete([n_bins] * m)``: index ``i`` of dimension ``j`` is the bin value
    ``low_j + i (high_j - low_j) / (n_bins - 1)`` of the wrapped env's Box.

    :param env: an env with a finite ``spaces.Box`` action space (any shape; flattened row-major)
    :param n_bins: bins per dimension (>= 2)
    """

    def __init__(self, env: gym.Env, n_bins: int = 11) -> None:
        super().__init__(env)
        box = env.action_space
        if not isinstance(box, spaces.Box):
            raise TypeError(f"BinnedActions needs a spaces.Box action space, got {box!r}")
        if not (isinstance(n_bins, int) and n_bins >= 2):
            raise ValueError(f"n_bins must be an integer >= 2, got {n_bins!r}")
        low, high = box.low.reshape(-1).astype(np.float64), box.high.reshape(-1).astype(np.float64)
        if not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise ValueError("BinnedActions needs finite Box bounds to place the bins on")
        self.box, self.n_bins = box, n_bins
        self.bins = uniform_bins(low, high, n_bins)  # (m, n_bins)
        self.action_space = spaces.MultiDiscrete([n_bins] * low.size)

    def action(self, action: Any) -> np.ndarray:
        """Bin indices ``(m,)`` -> the Box action (the wrapped env's shape and dtype)."""
        index = np.asarray(action, dtype=np.int64).reshape(-1)
        values = self.bins[np.arange(index.size), index]
        return values.reshape(self.box.shape).astype(self.box.dtype)
