"""The compatible off-policy deterministic actor-critic of Silver et al. 2014 (COPDAC-Q / COPDAC-GQ)."""

from sb3_pfpn.dpg.dpg import DPG, DivergenceError
from sb3_pfpn.dpg.policies import DPGPolicy, LinearPolicy, MlpPolicy

__all__ = ["DPG", "DPGPolicy", "DivergenceError", "LinearPolicy", "MlpPolicy"]
