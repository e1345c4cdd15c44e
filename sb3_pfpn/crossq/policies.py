"""PFPN policy for sb3-contrib's CrossQ.

The actor keeps CrossQ's batch-renorm latent network; only the Gaussian output layers are
replaced by the particle head. Resampling rewrites the head alone (after the last
batch-renorm layer), so the batch-renorm statistics stay consistent.
"""

from __future__ import annotations

from sb3_contrib.crossq.policies import Actor, CrossQPolicy

from sb3_pfpn.common.off_policy import PFPNOffPolicyMixin, PFPNSquashedActorMixin

__all__ = ["PFPNCrossQActor", "PFPNCrossQPolicy"]


class PFPNCrossQActor(PFPNSquashedActorMixin, Actor):  # type: ignore[misc]  # action_dist, latent_pi narrowed
    """CrossQ actor with a tanh-squashed particle mixture (see :class:`PFPNSquashedActorMixin`)."""


class PFPNCrossQPolicy(PFPNOffPolicyMixin, CrossQPolicy):  # type: ignore[misc]  # make_actor returns the PFPN actor
    """CrossQ policy whose actor is a PFPN (see :class:`~sb3_pfpn.common.off_policy.PFPNOffPolicyMixin`)."""

    sb3_policy = CrossQPolicy
    actor_class = PFPNCrossQActor
