"""The PFPN knobs every PFPN policy accepts, validated once, and the kwargs split shared by all policies."""

from __future__ import annotations

import inspect
import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from sb3_pfpn.common.checks import GAUSSIAN_ONLY_KWARGS, check_particle_kwargs, check_unknown_kwargs
from sb3_pfpn.common.particle_head import DETERMINISTIC_ACTIONS, RESAMPLE_CRITERIA, RESAMPLE_TARGETS, ParticleHead

__all__ = [
    "GAUSSIAN_ONLY_KWARGS",
    "LEGACY_ON_POLICY_LOGITS_GAIN",
    "ON_POLICY_LOGITS_GAIN",
    "ParticleOptions",
    "split_policy_kwargs",
]

#: The logits-layer gain of on-policy PFPN policies when ``logits_gain`` is None: the reference's
#: 1.0 since sb3-pfpn 0.2 (0.1 used SB3's action-head 0.01; the A/B behind the change is on the
#: results page).
ON_POLICY_LOGITS_GAIN = 1.0
#: What ``ent_coef`` rewards (:class:`ParticleOptions`'s ``entropy_bonus``).
ENTROPY_BONUSES = ("weights", "mixture")
#: The on-policy default of sb3-pfpn 0.1 (SB3's action-head gain): benchmark records whose settings
#: name no ``logits_gain`` were made with it.
LEGACY_ON_POLICY_LOGITS_GAIN = 0.01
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
    :param resample_threshold: weight statistic under which a particle is dead; ``None``
        gives the reference's ``0.05 / n_particles``
    :param resample_criterion: the statistic: ``"max"`` (reference), the particle's largest
        weight over the acted states since the last resampling, so it is dead only if it is
        near zero in every state; ``"mean"`` (ours), its average weight, so a particle that
        carries almost no mass is dead even if a few states still use it
    :param resample_targets: ``"live"`` (ours): a dead particle's target is drawn among the
        live particles; ``"all"``: among all particles, dead ones included (the reference's
        PPO Bullet setting)
    :param reset_moments: give every revived entry its target's optimizer moments (ours: its
        next steps are then its target's, see docs/algorithms/pfpn.md, 'Resampling dead
        particles'); ``False`` leaves them stale as the reference does
    :param logits_gain: orthogonal-init gain of the logits layer. ``None``: the reference's 1.0
        for on-policy policies (with ``ortho_init``; ``ON_POLICY_LOGITS_GAIN``), PyTorch's
        default ``Linear`` init for off-policy actors (as SB3 initialises their Gaussian heads);
        0.01 is SB3's action-head gain, the on-policy default of sb3-pfpn 0.1
    :param resample_jitter: off-policy (tanh-squashed) actors only: revive a particle at
        ``atanh(tanh(mu_t) + resample_jitter * u)``, ``u ~ U(-1, 1)``, the reference's TD3/DDPG
        rule (its ``act_noise``, 0.1); ``None`` (ours) jitters by the target's pre-tanh std
    :param resample_criterion: which weight statistic ``resample_threshold`` applies to:
        ``"max"`` (reference), the particle's largest weight over the acted states since the
        last check, so it is dead only if it is near zero in every state; ``"mean"`` (ours), its
        average weight, so a particle that carries almost no mass is dead even if a few states
        still use it
    :param deterministic_action: what ``predict(deterministic=True)`` does: ``"top"``
        (reference), the highest-weight particle's mean; ``"mean"`` (ours), the
        weight-averaged particle action ``sum_k w_k f(mu_k)``; ``"density"`` (ours), the particle
        mean where the mixture density is highest. Training is the same under every rule;
        TD3/DDPG actors, whose action *is* the top particle, accept only ``"top"``
    :param entropy_bonus: what an on-policy algorithm's ``ent_coef`` rewards (on-policy policies
        only): ``"weights"`` (reference), the categorical entropy of the weights summed over
        dimensions, which rewards only spreading weight over the particles; ``"mixture"`` (ours),
        a one-draw estimate of the mixture's own differential entropy, ``-log pi(a)`` at a
        reparameterised draw ``a`` (unbiased in value; its gradient flows through the draw), which
        also rewards the particles' spread: wider stds and means further apart
    :param logits_bound: a floor on the weights' temperature (ours; ``None``: the reference's
        unbounded logits): the logits become ``b * tanh(l / b)``, so within a dimension two weights
        differ by at most a factor ``exp(2 b)`` and the top weight of ``n`` particles is at most
        ``exp(2 b) / (exp(2 b) + n - 1)`` (0.69 at ``b = 1.5``, ``n = 10``): the weights cannot
        collapse onto one particle, however sharp the gradient pushes them
    :param ordinal: Tang & Agrawal's ordinal parameterisation of the weights (ours for PFPN;
        ``False``: the reference's softmax over free logits): with ``s_k = sigmoid(l_k)`` over the
        particles in their initial order, particle ``j`` gets the logit
        ``sum_{k <= j} log s_k + sum_{k > j} log(1 - s_k)``, so neighbouring particles share
        weight and a state moves the mixture's bulk along the axis rather than reweighting
        particles one by one. Requires ``resample=False``: the revival surgery splits a
        particle's weight through its own logit, which the ordinal map does not preserve
    """

    n_particles: int = 10
    learn_std: bool = True
    resample: bool = True
    resample_interval: int = 20_000
    resample_threshold: float | None = None
    resample_targets: str = "live"
    reset_moments: bool = True
    logits_gain: float | None = None
    resample_jitter: float | None = None
    resample_criterion: str = "max"
    deterministic_action: str = "top"
    entropy_bonus: str = "weights"
    logits_bound: float | None = None
    ordinal: bool = False

    def __post_init__(self) -> None:
        check_particle_kwargs(self.n_particles, self.resample_interval, self.resample_threshold)
        for name, upper in (("logits_gain", math.inf), ("resample_jitter", 1.0)):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 < value < upper
            if value is not None and not ok:
                raise ValueError(
                    f"{name} must be None or a number in (0, {upper}), got {value!r}"
                    + ("; the reference uses 1.0" if name == "logits_gain" else "; the reference uses 0.1")
                )
        if self.deterministic_action not in DETERMINISTIC_ACTIONS:
            raise ValueError(
                f"deterministic_action must be one of {DETERMINISTIC_ACTIONS}, got {self.deterministic_action!r} "
                "('top' is the reference's)"
            )
        if self.resample_criterion not in RESAMPLE_CRITERIA:
            raise ValueError(
                f"resample_criterion must be one of {RESAMPLE_CRITERIA}, got {self.resample_criterion!r} "
                "('max' is the reference's)"
            )
        if self.entropy_bonus not in ENTROPY_BONUSES:
            raise ValueError(
                f"entropy_bonus must be one of {ENTROPY_BONUSES}, got {self.entropy_bonus!r} ('weights' is the reference's)"
            )
        bound = self.logits_bound
        if bound is not None and not (isinstance(bound, (int, float)) and not isinstance(bound, bool) and bound > 0):
            raise ValueError(f"logits_bound must be None (the reference's unbounded logits) or a number > 0, got {bound!r}")
        if not isinstance(self.ordinal, (bool, np.bool_)):
            raise ValueError(f"ordinal must be True or False, got {self.ordinal!r}")
        if self.ordinal and self.resample:
            raise ValueError(
                "ordinal=True with resample=True: the resampling surgery splits a particle's weight through its own "
                "logit, which the ordinal map does not preserve. Pass resample=False with ordinal=True."
            )
        if self.resample_targets not in RESAMPLE_TARGETS:
            raise ValueError(f"resample_targets must be one of {RESAMPLE_TARGETS}, got {self.resample_targets!r}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, as accepted in ``policy_kwargs``."""
        return tuple(f.name for f in fields(cls))

    def to_kwargs(self) -> dict[str, Any]:
        """The options as keyword arguments (for ``_get_constructor_parameters``)."""
        return asdict(self)

    def make_head(self, latent_dim: int, loc: np.ndarray, std: np.ndarray, squashed: bool = False) -> ParticleHead:
        """A particle head with these options.

        :param latent_dim: size of the actor latent
        :param loc: initial particle means, ``(m, n_particles)``
        :param std: initial particle stds, ``(m, n_particles)``
        :param squashed: the policy squashes the particles with ``tanh`` (off-policy actors)
        :return: the head
        """
        if self.resample_jitter is not None and not squashed:
            raise ValueError(
                "resample_jitter is the tanh-space revival jitter of off-policy (squashed) actors "
                "(SAC/TD3/DDPG/TQC/CrossQ); on-policy particles are jittered by their target's std. Drop resample_jitter."
            )
        if self.entropy_bonus != "weights" and squashed:
            raise ValueError(
                "entropy_bonus chooses what an on-policy ent_coef rewards; off-policy actors (SAC/TQC/CrossQ) "
                "already score their draws by the mixture's exact density. Drop entropy_bonus."
            )
        kwargs = self.to_kwargs()
        kwargs.pop("n_particles")
        kwargs.pop("entropy_bonus")  # the distribution's, not the head's
        return ParticleHead(latent_dim, loc, std, squashed=squashed, **kwargs)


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
    parent_names = set(inspect.signature(parent.__init__).parameters) - _POSITIONAL - GAUSSIAN_ONLY_KWARGS  # type: ignore[misc]
    known = parent_names | set(ParticleOptions.names()) | set(extra)
    gaussian = sorted(GAUSSIAN_ONLY_KWARGS & set(kwargs))
    if gaussian:  # named as such: a close-match hint ("log_std_init" -> "ortho_init") would mislead
        raise TypeError(
            f"{owner} got {', '.join(map(repr, gaussian))}: Gaussian-only options (log_std_init, full_std, "
            "use_expln, squash_output, clip_mean) do not apply to a PFPN policy, whose action distribution is a "
            "particle mixture (its stds are the particles': see n_particles, learn_std). Drop them."
        )
    check_unknown_kwargs({k: v for k, v in kwargs.items() if k not in known}, known, owner)
    if kwargs.get("use_sde", False):
        raise ValueError(
            "use_sde=True (gSDE) is a Gaussian-policy exploration scheme; PFPN explores through its "
            "particle mixture. Set use_sde=False (the default) in the algorithm."
        )
    options = ParticleOptions(**{k: kwargs[k] for k in ParticleOptions.names() if k in kwargs})
    rest = {k: v for k, v in kwargs.items() if k in parent_names}
    return options, rest
