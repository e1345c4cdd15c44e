"""sb3-pfpn: Particle Filtering Policy Networks for Stable-Baselines3.

``import sb3_pfpn`` adds the ``PFPNMlpPolicy``, ``PFPNCnnPolicy`` and
``PFPNMultiInputPolicy`` aliases to PPO and A2C.
"""

from pathlib import Path

from sb3_pfpn.common.callbacks import PFPNLoggerCallback
from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import ParticleHead
from sb3_pfpn.common.policies import (
    PFPNActorCriticCnnPolicy,
    PFPNActorCriticPolicy,
    PFPNMultiInputActorCriticPolicy,
)
from sb3_pfpn.registration import register

__version__ = (Path(__file__).parent / "version.txt").read_text(encoding="utf-8").strip()

register()

__all__ = [
    "PFPNActorCriticCnnPolicy",
    "PFPNActorCriticPolicy",
    "PFPNLoggerCallback",
    "PFPNMultiInputActorCriticPolicy",
    "ParticleHead",
    "ParticleMixture",
    "__version__",
]
