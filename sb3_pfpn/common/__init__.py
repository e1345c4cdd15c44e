"""Pieces shared by every PFPN policy: the mixture, the particle head, the SB3 adapter, policies."""

from sb3_pfpn.common.callbacks import PFPNLoggerCallback
from sb3_pfpn.common.distributions import PFPNDistribution
from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import ParticleHead
from sb3_pfpn.common.policies import (
    PFPNActorCriticCnnPolicy,
    PFPNActorCriticPolicy,
    PFPNMultiInputActorCriticPolicy,
)

__all__ = [
    "PFPNActorCriticCnnPolicy",
    "PFPNActorCriticPolicy",
    "PFPNDistribution",
    "PFPNLoggerCallback",
    "PFPNMultiInputActorCriticPolicy",
    "ParticleHead",
    "ParticleMixture",
]
