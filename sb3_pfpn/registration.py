"""Registration: add the ``PFPN*`` (and ``Discretized*``) policy aliases to the supported algorithms.

Only *adds* keys to each algorithm's ``policy_aliases``; an existing key is never
replaced. Dotted paths and the classes themselves work without registration.
sb3-contrib is optional: its algorithms get aliases only when it imports.
"""

from __future__ import annotations

import importlib.util
import warnings

from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy

from sb3_pfpn.common.discrete import (
    DiscretizedActorCriticCnnPolicy,
    DiscretizedActorCriticPolicy,
    DiscretizedMultiInputActorCriticPolicy,
)
from sb3_pfpn.common.policies import (
    PFPNActorCriticCnnPolicy,
    PFPNActorCriticPolicy,
    PFPNMultiInputActorCriticPolicy,
)
from sb3_pfpn.sac.policies import PFPNSACCnnPolicy, PFPNSACMultiInputPolicy, PFPNSACPolicy
from sb3_pfpn.td3.policies import PFPNTD3CnnPolicy, PFPNTD3MultiInputPolicy, PFPNTD3Policy

__all__ = ["DISCRETIZED_ALIASES", "ON_POLICY_ALIASES", "add_policy_aliases", "register"]


def _aliases(
    mlp: type[BasePolicy], cnn: type[BasePolicy] | None, multi: type[BasePolicy] | None
) -> dict[str, type[BasePolicy]]:
    found = {"PFPNMlpPolicy": mlp, "PFPNCnnPolicy": cnn, "PFPNMultiInputPolicy": multi}
    return {k: v for k, v in found.items() if v is not None}


ON_POLICY_ALIASES = _aliases(PFPNActorCriticPolicy, PFPNActorCriticCnnPolicy, PFPNMultiInputActorCriticPolicy)
SAC_ALIASES = _aliases(PFPNSACPolicy, PFPNSACCnnPolicy, PFPNSACMultiInputPolicy)
TD3_ALIASES = _aliases(PFPNTD3Policy, PFPNTD3CnnPolicy, PFPNTD3MultiInputPolicy)
#: The DISCRETE baseline (fixed uniform bins), for PPO and A2C.
DISCRETIZED_ALIASES: dict[str, type[BasePolicy]] = {
    "DiscretizedMlpPolicy": DiscretizedActorCriticPolicy,
    "DiscretizedCnnPolicy": DiscretizedActorCriticCnnPolicy,
    "DiscretizedMultiInputPolicy": DiscretizedMultiInputActorCriticPolicy,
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


def contrib_available() -> bool:
    """Whether sb3-contrib is installed."""
    return importlib.util.find_spec("sb3_contrib") is not None


def _register_contrib() -> None:
    from sb3_contrib import TQC, TRPO, CrossQ, RecurrentPPO

    from sb3_pfpn.crossq.policies import PFPNCrossQPolicy
    from sb3_pfpn.ppo_recurrent.policies import (
        PFPNRecurrentActorCriticCnnPolicy,
        PFPNRecurrentActorCriticPolicy,
        PFPNRecurrentMultiInputActorCriticPolicy,
    )
    from sb3_pfpn.tqc.policies import PFPNTQCCnnPolicy, PFPNTQCMultiInputPolicy, PFPNTQCPolicy

    add_policy_aliases(TRPO, ON_POLICY_ALIASES)
    add_policy_aliases(TQC, _aliases(PFPNTQCPolicy, PFPNTQCCnnPolicy, PFPNTQCMultiInputPolicy))
    add_policy_aliases(CrossQ, _aliases(PFPNCrossQPolicy, None, None))
    recurrent = _aliases(
        PFPNRecurrentActorCriticPolicy, PFPNRecurrentActorCriticCnnPolicy, PFPNRecurrentMultiInputActorCriticPolicy
    )
    recurrent.update({k.replace("Policy", "LstmPolicy"): v for k, v in recurrent.items()})
    add_policy_aliases(RecurrentPPO, recurrent)


def register() -> None:
    """Add the PFPN aliases to every supported algorithm (idempotent)."""
    for on_policy in (PPO, A2C):
        add_policy_aliases(on_policy, ON_POLICY_ALIASES)
        add_policy_aliases(on_policy, DISCRETIZED_ALIASES)
    add_policy_aliases(SAC, SAC_ALIASES)
    for deterministic in (TD3, DDPG):
        add_policy_aliases(deterministic, TD3_ALIASES)
    if contrib_available():
        _register_contrib()
