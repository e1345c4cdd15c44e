"""PFPN policies for SB3's SAC."""

from __future__ import annotations

from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.sac.policies import Actor, SACPolicy

from sb3_pfpn.common.off_policy import PFPNOffPolicyMixin, PFPNSquashedActorMixin

__all__ = ["PFPNSACActor", "PFPNSACCnnPolicy", "PFPNSACMultiInputPolicy", "PFPNSACPolicy"]


class PFPNSACActor(PFPNSquashedActorMixin, Actor):  # type: ignore[misc]  # action_dist, latent_pi narrowed
    """SAC actor with a tanh-squashed particle mixture (see :class:`PFPNSquashedActorMixin`)."""


class PFPNSACPolicy(PFPNOffPolicyMixin, SACPolicy):  # type: ignore[misc]  # make_actor returns the PFPN actor
    """SAC policy whose actor is a PFPN (see :class:`~sb3_pfpn.common.off_policy.PFPNOffPolicyMixin`)."""

    sb3_policy = SACPolicy
    actor_class = PFPNSACActor


class PFPNSACCnnPolicy(PFPNSACPolicy):
    """:class:`PFPNSACPolicy` with ``NatureCNN`` by default (image observations)."""

    default_features_extractor = NatureCNN


class PFPNSACMultiInputPolicy(PFPNSACPolicy):
    """:class:`PFPNSACPolicy` with ``CombinedExtractor`` by default (dict observations)."""

    default_features_extractor = CombinedExtractor
