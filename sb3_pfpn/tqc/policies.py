"""PFPN policies for sb3-contrib's TQC."""

from __future__ import annotations

from sb3_contrib.tqc.policies import Actor, TQCPolicy
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN

from sb3_pfpn.common.off_policy import PFPNOffPolicyMixin, PFPNSquashedActorMixin

__all__ = ["PFPNTQCActor", "PFPNTQCCnnPolicy", "PFPNTQCMultiInputPolicy", "PFPNTQCPolicy"]


class PFPNTQCActor(PFPNSquashedActorMixin, Actor):  # type: ignore[misc]  # action_dist, latent_pi narrowed
    """TQC actor with a tanh-squashed particle mixture (see :class:`PFPNSquashedActorMixin`)."""


class PFPNTQCPolicy(PFPNOffPolicyMixin, TQCPolicy):  # type: ignore[misc]  # make_actor returns the PFPN actor
    """TQC policy whose actor is a PFPN (see :class:`~sb3_pfpn.common.off_policy.PFPNOffPolicyMixin`)."""

    sb3_policy = TQCPolicy
    actor_class = PFPNTQCActor


class PFPNTQCCnnPolicy(PFPNTQCPolicy):
    """:class:`PFPNTQCPolicy` with ``NatureCNN`` by default (image observations)."""

    default_features_extractor = NatureCNN


class PFPNTQCMultiInputPolicy(PFPNTQCPolicy):
    """:class:`PFPNTQCPolicy` with ``CombinedExtractor`` by default (dict observations)."""

    default_features_extractor = CombinedExtractor
