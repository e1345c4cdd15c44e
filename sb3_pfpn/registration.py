"""Registration: add the ``PFPN*`` policy aliases to the supported algorithms.

Only *adds* keys to each algorithm's ``policy_aliases``; an existing key is never
replaced. Dotted paths and the classes themselves work without registration.
"""

from __future__ import annotations

import warnings

from stable_baselines3 import A2C, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy

from sb3_pfpn.common.policies import (
    PFPNActorCriticCnnPolicy,
    PFPNActorCriticPolicy,
    PFPNMultiInputActorCriticPolicy,
)

__all__ = ["ON_POLICY_ALIASES", "add_policy_aliases", "register"]

ON_POLICY_ALIASES: dict[str, type[BasePolicy]] = {
    "PFPNMlpPolicy": PFPNActorCriticPolicy,
    "PFPNCnnPolicy": PFPNActorCriticCnnPolicy,
    "PFPNMultiInputPolicy": PFPNMultiInputActorCriticPolicy,
}


def add_policy_aliases(algo: type[BaseAlgorithm], aliases: dict[str, type[BasePolicy]]) -> None:
    """Add ``aliases`` to ``algo.policy_aliases`` without replacing existing keys.

    :param algo: an SB3 algorithm class
    :param aliases: alias -> policy class
    """
    if "policy_aliases" not in vars(algo):  # never write into a parent class's dict
        algo.policy_aliases = dict(algo.policy_aliases)
    for name, policy in aliases.items():
        existing = algo.policy_aliases.get(name)
        if existing is None:
            algo.policy_aliases[name] = policy
        elif existing is not policy:
            warnings.warn(
                f"{algo.__name__}.policy_aliases already maps {name!r} to {existing!r}; sb3_pfpn leaves it. "
                f"Pass the class {policy.__module__}.{policy.__qualname__} instead.",
                stacklevel=2,
            )


def register() -> None:
    """Add the PFPN aliases to PPO and A2C (idempotent)."""
    for algo in (PPO, A2C):
        add_policy_aliases(algo, ON_POLICY_ALIASES)
