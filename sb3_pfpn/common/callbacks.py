"""Callbacks: PFPN particle statistics into SB3's logger."""

from __future__ import annotations

import warnings

from stable_baselines3.common.callbacks import BaseCallback

from sb3_pfpn.common.particle_head import ParticleHead

__all__ = ["PFPNLoggerCallback", "find_particle_heads"]


def find_particle_heads(module: object) -> list[ParticleHead]:
    """Every :class:`ParticleHead` inside a policy (an empty list for non-PFPN policies)."""
    if not hasattr(module, "modules"):
        return []
    return [m for m in module.modules() if isinstance(m, ParticleHead)]


class PFPNLoggerCallback(BaseCallback):
    """Record the particle statistics at the end of every rollout.

    Keys (SB3 style, shown in the console and TensorBoard):
    ``train/dead_particles`` (dead now), ``train/resampled`` (particles rewritten since
    the last record), ``train/resampled_total`` and ``train/weight_entropy`` (mean
    weight entropy of the acted states, summed over action dimensions).

    Usage: ``model.learn(..., callback=PFPNLoggerCallback())``; in rl_zoo3 YAML:
    ``callback: sb3_pfpn.common.callbacks.PFPNLoggerCallback``.

    :param verbose: verbosity
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self._heads: list[ParticleHead] = []

    def _on_training_start(self) -> None:
        self._heads = find_particle_heads(self.model.policy)
        if not self._heads:
            warnings.warn(
                f"PFPNLoggerCallback: {type(self.model.policy).__name__} has no particle head, so there is nothing to log; "
                "use a PFPN policy (e.g. 'PFPNMlpPolicy') or drop the callback.",
                stacklevel=2,
            )

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        for index, head in enumerate(self._heads):
            suffix = "" if len(self._heads) == 1 else f"_{index}"
            for key, value in head.pop_log_stats().items():
                self.logger.record(f"train/{key}{suffix}", value)
