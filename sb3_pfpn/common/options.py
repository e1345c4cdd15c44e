"""The PFPN knobs every PFPN policy accepts, validated once, and the kwargs split shared by all policies."""

from __future__ import annotations

import inspect
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from sb3_pfpn.common.checks import check_particle_kwargs, check_unknown_kwargs
from sb3_pfpn.common.particle_head import RESAMPLE_TARGETS, ParticleHead

__all__ = ["GAUSSIAN_ONLY_KWARGS", "ParticleOptions", "split_policy_kwargs"]

#: SB3 policy arguments that only make sense for a Gaussian policy; PFPN policies refuse them.
GAUSSIAN_ONLY_KWARGS = frozenset({"log_std_init", "full_std", "use_expln", "squash_output", "clip_mean"})
#: Positional arguments of every SB3 policy constructor.
_POSITIONAL = frozenset({"self", "observation_space", "action_space", "lr_schedule", "args", "kwargs"})


@dataclass(frozen=True)
class ParticleOptions:
    """The PFPN knobs, passed as ``policy_kwargs`` to any PFPN policy.

    :param n_particles: particles per action dimension, >= 2 (reference: 10 on Bullet tasks)
    :param learn_std: train the particle log-stds (reference: yes)
    :param resample: resample dead particles automatically
    :param resample_interval: acted states between two resamplings; 20,000 is about 10 PPO
        rollouts of 2048 states (the reference's 1600 optimizer steps)
    :param resample_threshold: running-max weight under which a particle is dead; ``None``
        gives the reference's ``0.05 / n_particles``
    :param resample_targets: ``"live"`` (ours): a dead particle's target is drawn among the
        live particles; ``"all"``: among all particles, dead ones included (the reference's
        PPO Bullet setting)
    :param reset_moments: zero the optimizer moments of every rewritten entry (ours); ``False``
        leaves them stale as the reference does
    """

    n_particles: int = 10
    learn_std: bool = True
    resample: bool = True
    resample_interval: int = 20_000
    resample_threshold: float | None = None
    resample_targets: str = "live"
    reset_moments: bool = True

    def __post_init__(self) -> None:
        check_particle_kwargs(self.n_particles, self.resample_interval, self.resample_threshold)
        if self.resample_targets not in RESAMPLE_TARGETS:
            raise ValueError(f"resample_targets must be one of {RESAMPLE_TARGETS}, got {self.resample_targets!r}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, as accepted in ``policy_kwargs``."""
        return tuple(f.name for f in fields(cls))

    def to_kwargs(self) -> dict[str, Any]:
        """The options as keyword arguments (for ``_get_constructor_parameters``)."""
        return asdict(self)

    def make_head(self, latent_dim: int, loc: np.ndarray, std: np.ndarray) -> ParticleHead:
        """A particle head with these options.

        :param latent_dim: size of the actor latent
        :param loc: initial particle means, ``(m, n_particles)``
        :param std: initial particle stds, ``(m, n_particles)``
        :return: the head
        """
        kwargs = self.to_kwargs()
        kwargs.pop("n_particles")
        return ParticleHead(latent_dim, loc, std, **kwargs)


def split_policy_kwargs(
    kwargs: dict[str, Any], parent: type, owner: str, extra: tuple[str, ...] = ()
) -> tuple[ParticleOptions, dict[str, Any]]:
    """Split a PFPN policy's ``**kwargs`` into its :class:`ParticleOptions` and the parent's arguments.

    Raises a clear error for unknown names (with a close-match hint), Gaussian-only options
    and ``use_sde=True``.

    :param kwargs: the keyword arguments the policy received
    :param parent: the SB3 policy class whose constructor receives the rest
    :param owner: the policy's class name, for messages
    :param extra: further names the policy itself accepts
    :return: the options and the remaining keyword arguments
    """
    parent_names = set(inspect.signature(parent.__init__).parameters) - _POSITIONAL - GAUSSIAN_ONLY_KWARGS
    known = parent_names | set(ParticleOptions.names()) | set(extra)
    check_unknown_kwargs({k: v for k, v in kwargs.items() if k not in known}, known, owner)
    if kwargs.get("use_sde", False):
        raise ValueError(
            "use_sde=True (gSDE) is a Gaussian-policy exploration scheme; PFPN explores through its "
            "particle mixture. Set use_sde=False (the default) in the algorithm."
        )
    options = ParticleOptions(**{k: kwargs[k] for k in ParticleOptions.names() if k in kwargs})
    rest = {k: v for k, v in kwargs.items() if k in parent_names}
    return options, rest
