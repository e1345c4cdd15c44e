"""sb3-pfpn: Particle Filtering Policy Networks for Stable-Baselines3.

``import sb3_pfpn`` adds the ``PFPNMlpPolicy``, ``PFPNCnnPolicy`` and
``PFPNMultiInputPolicy`` aliases to every supported algorithm and registers the papers'
gymnasium environments; ``sb3_pfpn.DPG`` is the COPDAC-Q/GQ algorithm of Silver et al. 2014.
"""

from pathlib import Path

from sb3_pfpn import _moved
from sb3_pfpn.common.callbacks import PFPNLoggerCallback
from sb3_pfpn.common.discrete import (
    DiscretizedActorCriticCnnPolicy,
    DiscretizedActorCriticPolicy,
    DiscretizedMultiInputActorCriticPolicy,
)
from sb3_pfpn.common.features import RBFFeatures, TileCoding
from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import ParticleHead
from sb3_pfpn.common.policies import (
    PFPNActorCriticCnnPolicy,
    PFPNActorCriticPolicy,
    PFPNMultiInputActorCriticPolicy,
)
from sb3_pfpn.dpg import DPG
from sb3_pfpn.envs import register_envs
from sb3_pfpn.registration import register

__version__ = (Path(__file__).parent / "version.txt").read_text(encoding="utf-8").strip()

register()
register_envs()
_moved.install()  # the 0.2 paths of the modules that moved to sb3_pfpn.experiments

__all__ = [
    "DPG",
    "DiscretizedActorCriticCnnPolicy",
    "DiscretizedActorCriticPolicy",
    "DiscretizedMultiInputActorCriticPolicy",
    "PFPNActorCriticCnnPolicy",
    "PFPNActorCriticPolicy",
    "PFPNLoggerCallback",
    "PFPNMultiInputActorCriticPolicy",
    "ParticleHead",
    "ParticleMixture",
    "RBFFeatures",
    "TileCoding",
    "__version__",
]
