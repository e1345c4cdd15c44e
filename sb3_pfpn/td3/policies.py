"""PFPN policies for SB3's TD3 and DDPG."""

from __future__ import annotations

from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.td3.policies import Actor, TD3Policy

from sb3_pfpn.common.off_policy import PFPNDeterministicActorMixin, PFPNOffPolicyMixin

__all__ = ["PFPNTD3Actor", "PFPNTD3CnnPolicy", "PFPNTD3MultiInputPolicy", "PFPNTD3Policy"]


class PFPNTD3Actor(PFPNDeterministicActorMixin, Actor):
    """TD3/DDPG actor: the highest-weight squashed particle (see :class:`PFPNDeterministicActorMixin`)."""


class PFPNTD3Policy(PFPNOffPolicyMixin, TD3Policy):  # type: ignore[misc]  # make_actor returns the PFPN actor
    """TD3/DDPG policy whose actor is a PFPN (see :class:`~sb3_pfpn.common.off_policy.PFPNOffPolicyMixin`)."""

    sb3_policy = TD3Policy
    deterministic_actor = True
    actor_class = PFPNTD3Actor


class PFPNTD3CnnPolicy(PFPNTD3Policy):
    """:class:`PFPNTD3Policy` with ``NatureCNN`` by default (image observations)."""

    default_features_extractor = NatureCNN


class PFPNTD3MultiInputPolicy(PFPNTD3Policy):
    """:class:`PFPNTD3Policy` with ``CombinedExtractor`` by default (dict observations)."""

    default_features_extractor = CombinedExtractor
