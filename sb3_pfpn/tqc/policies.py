"""PFPN policies for sb3-contrib's TQC."""

from __future__ import annotations

from typing import Any

from sb3_contrib.tqc.policies import Actor, TQCPolicy
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN

from sb3_pfpn.common.off_policy import PFPNOffPolicyMixin, PFPNSquashedActorMixin

__all__ = ["PFPNTQCActor", "PFPNTQCCnnPolicy", "PFPNTQCMultiInputPolicy", "PFPNTQCPolicy"]


class PFPNTQCActor(PFPNSquashedActorMixin, Actor):
    """TQC actor with a tanh-squashed particle mixture (see :class:`PFPNSquashedActorMixin`)."""


class PFPNTQCPolicy(PFPNOffPolicyMixin, TQCPolicy):
    """TQC policy whose actor is a PFPN (see :class:`~sb3_pfpn.common.off_policy.PFPNOffPolicyMixin`)."""

    sb3_policy = TQCPolicy
    actor_class = PFPNTQCActor


class PFPNTQCCnnPolicy(PFPNTQCPolicy):
    """:class:`PFPNTQCPolicy` with ``NatureCNN`` (image observations).

    :param args: as :class:`PFPNTQCPolicy`
    :param features_extractor_class: ``NatureCNN`` by default
    :param kwargs: as :class:`PFPNTQCPolicy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class PFPNTQCMultiInputPolicy(PFPNTQCPolicy):
    """:class:`PFPNTQCPolicy` with ``CombinedExtractor`` (dict observations).

    :param args: as :class:`PFPNTQCPolicy`
    :param features_extractor_class: ``CombinedExtractor`` by default
    :param kwargs: as :class:`PFPNTQCPolicy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = CombinedExtractor, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)
