"""The papers' environments, registered with gymnasium on ``import sb3_pfpn``.

- ``sb3_pfpn/ContinuousBandit-v0`` (kwargs ``m``, ``problem_seed``, ...), also as
  ``ContinuousBandit10-v0``, ``ContinuousBandit25-v0``, ``ContinuousBandit50-v0``;
- ``sb3_pfpn/PuddleWorld-v0`` (episodes cut at 5000 steps, as in the DPG paper);
- ``sb3_pfpn/InvertedPendulumSwingUp-v0``, Doya's pendulum of the DPG paper's section 5.2
  (episodes cut at 5000 steps);
- ``sb3_pfpn/MultiGoal-v0`` and ``sb3_pfpn/MultiGoal1D-v0``, the PFPN reference's multi-goal
  toys (its ``TwoDimensionBandit-v0`` / ``OneDimensionBandit-v0``, episodes cut at 10 steps).

And a wrapper: :class:`~sb3_pfpn.envs.binned.BinnedActions` shows a Box-action env through
``MultiDiscrete`` bin indices (SB3's own categorical policies over DISCRETE's bins).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_pfpn.envs.bandit import ContinuousBanditEnv
from sb3_pfpn.envs.binned import BinnedActions
from sb3_pfpn.envs.multigoal import MultiGoalEnv
from sb3_pfpn.envs.pendulum import InvertedPendulumSwingUpEnv
from sb3_pfpn.envs.puddle import PuddleWorldEnv

__all__ = [
    "BinnedActions",
    "ContinuousBanditEnv",
    "InvertedPendulumSwingUpEnv",
    "MultiGoalEnv",
    "PuddleWorldEnv",
    "register_envs",
]


def register_envs() -> None:
    """Register the environments (idempotent)."""
    specs: dict[str, tuple[str, dict[str, Any], int]] = {
        "sb3_pfpn/ContinuousBandit-v0": ("sb3_pfpn.envs.bandit:ContinuousBanditEnv", {}, 1),
        "sb3_pfpn/ContinuousBandit10-v0": ("sb3_pfpn.envs.bandit:ContinuousBanditEnv", {"m": 10}, 1),
        "sb3_pfpn/ContinuousBandit25-v0": ("sb3_pfpn.envs.bandit:ContinuousBanditEnv", {"m": 25}, 1),
        "sb3_pfpn/ContinuousBandit50-v0": ("sb3_pfpn.envs.bandit:ContinuousBanditEnv", {"m": 50}, 1),
        "sb3_pfpn/PuddleWorld-v0": ("sb3_pfpn.envs.puddle:PuddleWorldEnv", {}, 5000),
        "sb3_pfpn/InvertedPendulumSwingUp-v0": ("sb3_pfpn.envs.pendulum:InvertedPendulumSwingUpEnv", {}, 5000),
        "sb3_pfpn/MultiGoal-v0": ("sb3_pfpn.envs.multigoal:MultiGoalEnv", {}, 10),
        "sb3_pfpn/MultiGoal1D-v0": (
            "sb3_pfpn.envs.multigoal:MultiGoalEnv",
            {"goals": ((-0.25,), (0.75,)), "squared": True},
            10,
        ),
    }
    for env_id, (entry_point, kwargs, steps) in specs.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=entry_point, kwargs=kwargs, max_episode_steps=steps)
