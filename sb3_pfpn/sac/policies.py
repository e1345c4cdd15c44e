"""PFPN policies for SB3's SAC."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.sac.policies import Actor, SACPolicy

from sb3_pfpn.common.off_policy import PFPNOffPolicyMixin, PFPNSquashedActorMixin

__all__ = ["PFPNSACActor", "PFPNSACCnnPolicy", "PFPNSACMultiInputPolicy", "PFPNSACPolicy"]


class PFPNSACActor(PFPNSquashedActorMixin, Actor):
    """SAC actor with a tanh-squashed particle mixture (see :class:`PFPNSquashedActorMixin`)."""


class PFPNSACPolicy(PFPNOffPolicyMixin, SACPolicy):
    """SAC policy whose actor is a PFPN (see :class:`~sb3_pfpn.common.off_policy.PFPNOffPolicyMixin`)."""

    sb3_policy = SACPolicy
    actor_class = PFPNSACActor


class PFPNSACCnnPolicy(PFPNSACPolicy):
    """:class:`PFPNSACPolicy` with ``NatureCNN`` (image observations).

    :param args: as :class:`PFPNSACPolicy`
    :param features_extractor_class: ``NatureCNN`` by default
    :param kwargs: as :class:`PFPNSACPolicy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class PFPNSACMultiInputPolicy(PFPNSACPolicy):
    """:class:`PFPNSACPolicy` with ``CombinedExtractor`` (dict observations).

    :param args: as :class:`PFPNSACPolicy`
    :param features_extractor_class: ``CombinedExtractor`` by default
    :param kwargs: as :class:`PFPNSACPolicy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = CombinedExtractor, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)
