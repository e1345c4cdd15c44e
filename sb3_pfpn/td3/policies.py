"""PFPN policies for SB3's TD3 and DDPG."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.td3.policies import Actor, TD3Policy

from sb3_pfpn.common.off_policy import PFPNDeterministicActorMixin, PFPNOffPolicyMixin

__all__ = ["PFPNTD3Actor", "PFPNTD3CnnPolicy", "PFPNTD3MultiInputPolicy", "PFPNTD3Policy"]


class PFPNTD3Actor(PFPNDeterministicActorMixin, Actor):
    """TD3/DDPG actor: the highest-weight squashed particle (see :class:`PFPNDeterministicActorMixin`)."""


class PFPNTD3Policy(PFPNOffPolicyMixin, TD3Policy):
    """TD3/DDPG policy whose actor is a PFPN (see :class:`~sb3_pfpn.common.off_policy.PFPNOffPolicyMixin`)."""

    sb3_policy = TD3Policy
    deterministic_actor = True
    actor_class = PFPNTD3Actor


class PFPNTD3CnnPolicy(PFPNTD3Policy):
    """:class:`PFPNTD3Policy` with ``NatureCNN`` (image observations).

    :param args: as :class:`PFPNTD3Policy`
    :param features_extractor_class: ``NatureCNN`` by default
    :param kwargs: as :class:`PFPNTD3Policy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class PFPNTD3MultiInputPolicy(PFPNTD3Policy):
    """:class:`PFPNTD3Policy` with ``CombinedExtractor`` (dict observations).

    :param args: as :class:`PFPNTD3Policy`
    :param features_extractor_class: ``CombinedExtractor`` by default
    :param kwargs: as :class:`PFPNTD3Policy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = CombinedExtractor, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)
