"""The particle head: particle parameters, logits layer, statistics and resampling.

Owns, for ``m`` action dimensions and ``n`` particles per dimension:

- ``loc``, ``log_std``: the particles, ``(m, n)`` (``nn.Parameter``; ``log_std`` is a
  buffer when stds are not learned);
- ``logits_net``: one ``nn.Linear(latent_dim, m * n)``, row ``i * n + k`` is the
  logit of particle ``k`` of dimension ``i``;
- running statistics of the weights over the states the policy acted on
  (``weight_max``, ``weight_sum``, ``(m, n)``) and a counter of those states, all
  buffers, so they survive ``save``/``load``;
- the dead-particle resampling of the PFPN reference implementation (docs: algorithms/pfpn).
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from torch import nn

from sb3_pfpn.common.mixture import ParticleMixture, softmax

__all__ = [
    "NOT_COUNTED",
    "RESAMPLE_TARGETS",
    "ParticleHead",
    "ResamplePlan",
    "bound_logits",
    "called_from_collection",
    "even_particles",
    "init_logits_layer",
    "squashed_particles",
]

#: Clip of the copied log-std during resampling (reference values).
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
#: Smallest magnitude of the uniform jitter ``u`` (reference: 1e-4), so a copy never sits on its target.
MIN_JITTER = 1e-4
#: Clamp before ``atanh`` of a tanh-space jitter (reference: 1e-6).
ATANH_EPS = 1e-6
#: How a dead particle's target is drawn: ``"live"`` (ours) or ``"all"`` (the reference's PPO setting).
RESAMPLE_TARGETS = ("live", "all")
#: Which running statistic of a particle's weight decides it is dead: ``"max"`` (the reference:
#: its largest weight over the acted states) or ``"mean"`` (ours: its average weight).
RESAMPLE_CRITERIA = ("max", "mean")
#: The deterministic action: ``"top"`` (the reference: the highest-weight particle's mean) or
#: ``"mean"`` (ours: the weight-averaged particle action ``sum_k w_k f(mu_k)``) or ``"density"``
#: (ours: the particle mean where the mixture density is highest).
DETERMINISTIC_ACTIONS = ("top", "mean", "density")
#: Adam-family first moments (``exp_avg``) of the logits weight smaller than this in magnitude
#: are set to 0 on the CPU, every :data:`MOMENT_FLOOR_INTERVAL` optimizer steps
#: (:meth:`ParticleHead.floor_moments`).
MOMENT_FLOOR = 1e-30
#: Optimizer steps between two passes of the moment floor. A moment of a dead unit decays by
#: ``beta1`` per step (Adam's default 0.9), so from just above :data:`MOMENT_FLOOR` it needs ~175
#: steps to reach the subnormal range (< 1.2e-38): a pass every 16 steps floors it long before
#: (for any ``beta1 >= 0.32``; a smaller ``beta1`` crosses the subnormal range in a step or two).
MOMENT_FLOOR_INTERVAL = 16


@dataclass
class ResamplePlan:
    """What one resampling rewrote.

    :param rows: logits-layer rows rewritten (revived particles and live targets), ``i * n + k``
    :param entries: ``(i, j)`` of the revived particles
    :param row_sources: for each of ``rows``, the row it was copied from (a live target's own
        row for the target itself, whose bias only shifted)
    :param entry_sources: for each of ``entries``, the ``(i, t)`` of its target particle
    """

    rows: list[int] = field(default_factory=list)
    entries: list[tuple[int, int]] = field(default_factory=list)
    row_sources: list[int] = field(default_factory=list)
    entry_sources: list[tuple[int, int]] = field(default_factory=list)

    @property
    def count(self) -> int:
        """Number of particles revived."""
        return len(self.entries)

    def entry_index(self) -> tuple[th.Tensor, th.Tensor]:
        """The revived entries as two index tensors ``(i, j)`` for ``(m, n)`` arrays."""
        return _pair_index(self.entries)

    def entry_source_index(self) -> tuple[th.Tensor, th.Tensor]:
        """The revived entries' targets as two index tensors ``(i, t)``, parallel to :meth:`entry_index`."""
        return _pair_index(self.entry_sources)


def _pair_index(pairs: list[tuple[int, int]]) -> tuple[th.Tensor, th.Tensor]:
    return th.as_tensor([p[0] for p in pairs], dtype=th.long), th.as_tensor([p[1] for p in pairs], dtype=th.long)


def even_particles(low: np.ndarray, high: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Particles evenly spaced over ``[low_i, high_i]`` including the end points.

    :param low: lower bounds, ``(m,)``
    :param high: upper bounds, ``(m,)``
    :param n: particles per dimension, >= 2
    :return: means ``(m, n)`` and stds ``(m, n)`` (one spacing, ``(high - low) / (n - 1)``)
    """
    frac = np.arange(n, dtype=np.float64) / (n - 1)
    loc = low[:, None] + (high - low)[:, None] * frac[None, :]
    std = np.repeat(((high - low) / (n - 1))[:, None], n, axis=1)
    return loc, std


def squashed_particles(m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Particles for a ``tanh``-squashed mixture (the reference implementation's placement).

    Centres evenly spaced in tanh space, ``c_k = -1 + (2/n)(k + 0.5)``, means
    ``atanh(c_k)``; each std is the larger pre-tanh gap to a neighbour.

    :param m: action dimensions
    :param n: particles per dimension, >= 2
    :return: pre-tanh means ``(m, n)`` and stds ``(m, n)``
    """
    c = -1.0 + (2.0 / n) * (np.arange(n, dtype=np.float64) + 0.5)
    x = np.arctanh(c)
    gaps = np.diff(x)
    left = np.concatenate([gaps[:1], gaps])
    right = np.concatenate([gaps, gaps[-1:]])
    std = np.maximum(left, right)
    return np.repeat(x[None, :], m, axis=0), np.repeat(std[None, :], m, axis=0)


class ParticleHead(nn.Module):
    """Particles, logits layer, weight statistics and dead-particle resampling.

    :param latent_dim: size of the actor latent fed to the logits layer
    :param loc: initial particle means, ``(m, n)``
    :param std: initial particle stds, ``(m, n)``, > 0
    :param learn_std: whether the particle log-stds are trained
    :param resample: whether dead particles are resampled automatically
    :param resample_interval: acted states between two automatic resamplings
    :param resample_threshold: a particle whose running statistic (``resample_criterion``)
        stays below this is dead; ``None`` gives the reference's ``0.05 / n``
    :param resample_criterion: ``"max"`` (reference): dead when its largest weight over the
        acted states is under the threshold, i.e. it is near zero in *every* state;
        ``"mean"``: dead when its average weight is (it carries almost no mass overall, though
        a few states may still use it)
    :param deterministic_action: ``"top"`` (reference): the deterministic action is the
        highest-weight particle's mean; ``"mean"``: the weight-averaged particle action
        ``sum_k w_k f(mu_k)`` (``f`` = ``tanh`` on squashed heads); ``"density"``: the particle
        mean of highest mixture density; see :meth:`sb3_pfpn.common.mixture.ParticleMixture.deterministic`
    :param resample_targets: ``"live"`` draws a dead particle's target among live particles
        (ours), ``"all"`` among all particles, dead ones included (the reference's PPO setting)
    :param reset_moments: give every revived entry its target's optimizer moments (ours; the
        reference leaves them stale)
    :param logits_gain: orthogonal-init gain of the logits layer; ``None`` keeps the layer's
        PyTorch default init (the policy may re-initialise it: on-policy policies use SB3's
        action-head gain 0.01 unless this is set; the reference uses 1.0)
    :param resample_jitter: squashed heads only: jitter a revived particle in tanh space,
        ``tanh(mu_t) + resample_jitter * u`` mapped back with ``atanh`` (the reference's TD3/DDPG
        rule, with its ``act_noise`` 0.1); ``None`` jitters in pre-tanh space by the target's std
    :param squashed: whether the policy squashes the particles with ``tanh``
    """

    weight_max: th.Tensor
    weight_sum: th.Tensor
    log_entropy_sum: th.Tensor
    log_spread_sum: th.Tensor
    log_top_sum: th.Tensor
    log_states: th.Tensor
    n_acted: th.Tensor
    n_resampled: th.Tensor
    resample_pending: th.Tensor

    #: Buffers that pending acted states fold into; reading one first folds them (see :meth:`flush_statistics`).
    _STAT_BUFFERS = frozenset(
        {"weight_max", "weight_sum", "n_acted", "log_entropy_sum", "log_spread_sum", "log_top_sum", "log_states"}
    )
    #: A state's dimension counts as collapsed onto one particle when its top weight exceeds this.
    TOP_WEIGHT_LEVEL = 0.9
    #: Queued acted states after which :meth:`observe` folds them anyway.
    MAX_PENDING = 4096
    #: Floats the acted-state queue holds at most (4 MiB of float32): large ``m * n`` get fewer rows.
    QUEUE_FLOATS = 1 << 20

    def __init__(
        self,
        latent_dim: int,
        loc: np.ndarray,
        std: np.ndarray,
        learn_std: bool = True,
        resample: bool = True,
        resample_interval: int = 20_000,
        resample_threshold: float | None = None,
        resample_targets: str = "live",
        reset_moments: bool = True,
        logits_gain: float | None = None,
        resample_jitter: float | None = None,
        resample_criterion: str = "max",
        deterministic_action: str = "top",
        squashed: bool = False,
        logits_bound: float | None = None,
    ) -> None:
        super().__init__()
        m, n = loc.shape
        self.action_dim, self.n_particles = m, n
        self.learn_std = learn_std
        self.resample = resample
        self.resample_interval = resample_interval
        self.resample_threshold = 0.05 / n if resample_threshold is None else resample_threshold
        self.resample_targets = resample_targets
        self.reset_moments = reset_moments
        self.logits_gain = logits_gain
        self.resample_jitter = resample_jitter
        for name, value, allowed in (
            ("resample_criterion", resample_criterion, RESAMPLE_CRITERIA),
            ("deterministic_action", deterministic_action, DETERMINISTIC_ACTIONS),
        ):
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
        self.resample_criterion = resample_criterion
        self.deterministic_action = deterministic_action
        self.squashed = squashed
        self.logits_bound = logits_bound
        self.logits_net = nn.Linear(latent_dim, m * n)
        if logits_gain is not None:
            init_logits_layer(self.logits_net, logits_gain)
        self.loc = nn.Parameter(th.as_tensor(loc, dtype=th.float32))
        log_std = th.log(th.as_tensor(std, dtype=th.float32))
        if learn_std:
            self.log_std = nn.Parameter(log_std)
        else:
            self.register_buffer("log_std", log_std)
        self.register_buffer("weight_max", th.zeros(m, n))
        self.register_buffer("weight_sum", th.zeros(m, n))
        # Counters are float64 buffers (exact up to 2^53), so every state_dict entry is a floating
        # tensor as generic SB3 tooling expects. They stay on the CPU whatever device or dtype the
        # module moves to (``_apply``): float64 lives there on every machine (MPS has none), and
        # the code reads and writes them from the Python mirrors in ``_count`` without a device sync.
        self.register_buffer("n_acted", th.zeros((), dtype=th.float64))
        self.register_buffer("n_resampled", th.zeros((), dtype=th.float64))
        # 1.0 when a gradient phase has run since the last collection began; a due
        # resampling waits for the next collection start. A loaded value reads back as loaded.
        self.register_buffer("resample_pending", th.zeros((), dtype=th.float64))
        # Logging accumulators: non-persistent buffers (they follow .to(device), are not saved).
        # (weight entropy per dimension, summed over acted states; its sum is the logged total)
        self.register_buffer("log_entropy_sum", th.zeros(m), persistent=False)
        self.register_buffer("log_spread_sum", th.zeros(()), persistent=False)
        # (acted state, dimension) pairs whose top weight exceeds TOP_WEIGHT_LEVEL
        self.register_buffer("log_top_sum", th.zeros(()), persistent=False)
        self.register_buffer("log_states", th.zeros((), dtype=th.float64), persistent=False)
        # Plain (non-Module) state, kept in dicts: nn.Module.__setattr__ is slow on the per-step path.
        self._flags = {"tracking": False}
        # (the counters' mirrors hold what was loaded exactly, so they are floats after a load)
        self._count: dict[str, Any] = {"acted": 0, "resampled": 0, "pending": 0, "logged_resampled": 0, "floor_steps": 0}
        # gradient phases in a row that began with no acted state counted (see mark_gradient_phase)
        self._count["idle_phases"] = 0
        # Weights of acted states not yet folded into the statistics: the first
        # ``_count["queued"]`` rows of ``_queue`` ``(capacity, m, n)``, allocated at the first
        # acting step. The parameters do not change while collecting, so one batched pass per
        # rollout replaces the per-step reductions.
        self._count["queued"] = 0
        self.__dict__["_queue"] = None

    def extra_repr(self) -> str:
        """The particle layout and the resampling settings, for ``print(model.policy)``."""
        loc = self.loc.detach()
        span = f"[{float(loc.min()):.3g}, {float(loc.max()):.3g}]" + (" pre-tanh" if self.squashed else "")
        std = self.log_std.detach().exp()
        resample = (
            f"resample_interval={self.resample_interval}, resample_threshold={self.resample_threshold:.4g}, "
            f"resample_criterion={self.resample_criterion!r}, "
            f"resample_targets={self.resample_targets!r}, reset_moments={self.reset_moments}"
            + (f", resample_jitter={self.resample_jitter}" if self.resample_jitter is not None else "")
            if self.resample
            else "resample=False"
        )
        return (
            f"action_dim={self.action_dim}, n_particles={self.n_particles}, squashed={self.squashed}, "
            f"loc in {span}, std in [{float(std.min()):.3g}, {float(std.max()):.3g}], learn_std={self.learn_std}, "
            f"logits_gain={self.logits_gain}, deterministic_action={self.deterministic_action!r}, "
            + (f"logits_bound={self.logits_bound}, " if self.logits_bound is not None else "")
            + resample
        )

    def __getattr__(self, name: str) -> Any:
        # Reading a statistics buffer folds the pending acted states first, so every reader
        # (tests, plots, the resampling) sees the same numbers as with per-step updates.
        if name in ParticleHead._STAT_BUFFERS:
            self.flush_statistics()
        return super().__getattr__(name)

    def _apply(self, fn: Any, recurse: bool = True) -> ParticleHead:
        # the counters stay CPU float64 (see __init__): moved and cast with everything else, they
        # would lose exactness in float32 and fail on a device without float64
        counters = {name: self._buffers.pop(name) for name in COUNTERS}
        try:
            super()._apply(fn, recurse)
        finally:
            self._buffers.update(counters)
        return self

    # ----- forward and statistics ---------------------------------------------------
    def forward(self, latent: th.Tensor) -> th.Tensor:
        """Logits of the weights.

        :param latent: actor latent, ``(B, latent_dim)``
        :return: logits, ``(B, m, n)``
        """
        # the layer's own call would add a second module call per acting step; it is always a Linear
        layer = self.logits_net
        logits = F.linear(latent, layer.weight, layer.bias).view(-1, self.action_dim, self.n_particles)
        return logits if self.logits_bound is None else bound_logits(logits, self.logits_bound)

    def particle_major_logits(self, latent: th.Tensor) -> th.Tensor:
        """The logits of :meth:`forward` in the ``(n, m, B)`` layout of the fused SAC pass.

        One ``addmm`` with the layer's rows reordered to particle-major (a copy of the small weight,
        not of the ``(B, m, n)`` logits), so its output and gradient need no transposition.

        :param latent: actor latent, ``(B, latent_dim)``
        :return: logits, ``(n, m, B)``
        """
        m, n = self.action_dim, self.n_particles
        weight = self.logits_net.weight.view(m, n, -1).transpose(0, 1).reshape(m * n, -1)
        bias = self.logits_net.bias.view(m, n).t().reshape(m * n, 1)
        logits = th.addmm(bias, weight, latent.t()).view(n, m, -1)
        return logits if self.logits_bound is None else bound_logits(logits, self.logits_bound)

    @property
    def std(self) -> th.Tensor:
        """Particle stds, ``(m, n)``."""
        return self.log_std.exp()

    @property
    def acted_states(self) -> int:
        """Acted states counted since the last resampling (or reset), without a device sync."""
        return self._count["acted"]

    @contextlib.contextmanager
    def tracking(self) -> Iterator[None]:
        """Within this context every mixture passed to :meth:`observe` counts as acted states."""
        self._flags["tracking"] = True
        try:
            yield
        finally:
            self._flags["tracking"] = False

    @property
    def queued_states(self) -> int:
        """Acted states whose weights are queued, not yet folded into the statistics."""
        return self._count["queued"]

    def observe(self, mixture: ParticleMixture) -> None:
        """Queue a mixture's weights as acted states when inside :meth:`tracking` (else no-op).

        The weights (already computed to act) are copied into a preallocated queue and folded
        into the statistics in one batched pass (:meth:`flush_statistics`) at the next gradient
        phase (on-policy heads), a read of the statistics, or when the queue is full.

        :param mixture: the mixture the policy is about to act with, batch ``(B,)``
        """
        if self._flags["tracking"]:
            self._enqueue(mixture.weights)

    def observe_weights(self, weights: th.Tensor) -> None:
        """:meth:`observe` from the weights ``(B, m, n)`` of the mixture acted with (no distribution object).

        :param weights: the weights the policy is about to act with
        """
        if self._flags["tracking"]:
            self._enqueue(weights)

    def observe_logits(self, logits: th.Tensor) -> None:
        """:meth:`observe` from the logits ``(B, m, n)`` of the mixture acted with (no distribution object).

        :param logits: the logits the policy is about to act with
        """
        if self._flags["tracking"]:
            self._enqueue(softmax(logits.detach()))

    def _enqueue(self, weights: th.Tensor) -> None:
        """Count acted states' weights ``(*batch, m, n)`` and copy them into the queue.

        The queue is one fixed tensor, so acting allocates nothing that outlives the step.
        Keeping each step's weights tensor alive until the fold instead (a list of references)
        pinned thousands of small blocks across the heap that ``train()``'s temporaries are
        carved from: measured on TD3, 7-14 page faults per ``learn()`` step against ~1 for the
        Gaussian, and none with this queue.
        """
        m, n = self.action_dim, self.n_particles
        shape = weights.shape
        if shape[-2:] != (m, n):
            raise ValueError(f"acted-state weights must be (*batch, {m}, {n}) for this head, got {tuple(shape)}")
        weights = weights.detach()
        if len(shape) != 3:
            weights = weights.reshape(-1, m, n)
        count, queue = self._count, self.__dict__["_queue"]
        used, rows = count["queued"], weights.shape[0]
        count["acted"] += rows
        if queue is None or queue.dtype != weights.dtype or queue.device != weights.device:
            queue = self._new_queue(weights)
            used = 0
        if used + rows > queue.shape[0]:
            self.flush_statistics()
            used = 0
            if rows > queue.shape[0]:  # more states than the queue holds: fold them at once
                self._fold(weights)
                return
        queue.narrow(0, used, rows).copy_(weights)  # cheaper than a slice assignment
        count["queued"] = used + rows

    def _new_queue(self, weights: th.Tensor) -> th.Tensor:
        """Fold what is queued and allocate the queue for weights of this dtype and device."""
        self.flush_statistics()
        m, n = self.action_dim, self.n_particles
        capacity = max(1, min(self.MAX_PENDING, self.QUEUE_FLOATS // (m * n)))
        with th.inference_mode(False):  # a normal tensor, also when acting under inference mode
            queue = th.empty((capacity, m, n), dtype=weights.dtype, device=weights.device)
        self.__dict__["_queue"] = queue
        return queue

    @th.no_grad()
    def flush_statistics(self) -> None:
        """Fold the queued acted states into the running max / sum of the weights (one batched pass)."""
        used = self._count["queued"]
        if not used:
            return
        self._count["queued"] = 0
        self._fold(self.__dict__["_queue"][:used])

    @th.no_grad()
    def _fold(self, w: th.Tensor) -> None:
        """Fold acted states' weights ``(B, m, n)`` into the statistics (``n_acted`` is already counted)."""
        buffers = self._buffers
        weight_max, weight_sum = buffers["weight_max"], buffers["weight_sum"]
        assert weight_max is not None and weight_sum is not None
        w = w.to(weight_max.device)  # a no-op unless the head moved since the states were queued
        th.maximum(weight_max, w.amax(dim=0), out=weight_max)
        weight_sum.add_(w.sum(dim=0))
        self._set_counter("n_acted", self._count["acted"])
        entropy_sum, states = buffers["log_entropy_sum"], buffers["log_states"]
        assert entropy_sum is not None and states is not None
        entropy_sum.add_(th.special.entr(w).sum(dim=(0, 2)))
        top_sum = buffers["log_top_sum"]
        assert top_sum is not None
        top_sum.add_((w.amax(dim=-1) > self.TOP_WEIGHT_LEVEL).sum())
        if not self.squashed:  # the mixture's std per state and dimension (no closed form under tanh)
            loc, var = self.loc.detach(), self.log_std.detach().mul(2.0).exp()
            mean = (w * loc).sum(dim=-1)
            spread = ((w * (var + loc * loc)).sum(dim=-1) - mean * mean).clamp_min_(0.0).sqrt_()
            spread_sum = buffers["log_spread_sum"]
            assert spread_sum is not None
            spread_sum.add_(spread.mean(dim=-1).sum())
        states.add_(w.shape[0])

    @th.no_grad()
    def update_statistics(self, weights: th.Tensor) -> None:
        """Fold a batch of acted states into the running max / sum of the weights now.

        :param weights: weights of the acted states, ``(B, m, n)``
        """
        self._enqueue(weights)
        self.flush_statistics()

    def _set_counter(self, name: str, value: float) -> None:
        buffer = self._buffers[name]
        assert buffer is not None
        buffer.fill_(value)  # a CPU buffer: no device work, no sync

    def reset_statistics(self) -> None:
        """Forget the weight statistics and the acted-state counter."""
        self._count["queued"] = 0
        self.weight_max.zero_()
        self.weight_sum.zero_()
        self._count["acted"] = 0
        self._set_counter("n_acted", 0)

    def dead_mask(self) -> th.Tensor:
        """Which particles are dead, ``(m, n)`` bool (all False before any acted state)."""
        self.flush_statistics()
        if self._count["acted"] == 0:
            return th.zeros_like(self.weight_max, dtype=th.bool)
        if self.resample_criterion == "mean":
            return self.weight_sum < self.resample_threshold * self._count["acted"]
        return self.weight_max < self.resample_threshold

    def pop_log_stats(self) -> dict[str, float]:
        """Quantities for SB3's logger since the last call, then reset those counters.

        :return: ``dead_particles`` (now), ``resampled`` (particles rewritten since the last
            call), ``resampled_total``, ``weight_entropy`` (mean over acted states, summed
            over dimensions; NaN if none), ``weight_entropy_d<i>`` (the same for dimension ``i``
            alone), ``top_weight_share`` (the share of acted (state, dimension) pairs whose top
            weight exceeds :attr:`TOP_WEIGHT_LEVEL`: how far the weights have collapsed onto one
            particle) and, for unsquashed (on-policy) heads,
            ``action_spread``: the mixture's standard deviation, averaged over acted states and
            action dimensions (what a Gaussian policy's ``std`` is to it)
        """
        self.flush_statistics()
        states = int(self.log_states)
        per_dim = (self.log_entropy_sum / states).tolist() if states else [float("nan")] * self.action_dim
        stats = {
            "dead_particles": float(self.dead_mask().sum()),
            "resampled": float(self._count["logged_resampled"]),
            "resampled_total": float(self._count["resampled"]),
            "weight_entropy": float(sum(per_dim)),
            **{f"weight_entropy_d{i}": value for i, value in enumerate(per_dim)},
            "top_weight_share": float(self.log_top_sum) / (states * self.action_dim) if states else float("nan"),
        }
        if not self.squashed:
            stats["action_spread"] = float(self.log_spread_sum) / states if states else float("nan")
        self._count["logged_resampled"] = 0
        self.log_entropy_sum.zero_()
        self.log_spread_sum.zero_()
        self.log_top_sum.zero_()
        self.log_states.zero_()
        return stats

    def _save_to_state_dict(self, destination: dict[str, Any], prefix: str, keep_vars: bool) -> None:
        self.flush_statistics()
        super()._save_to_state_dict(destination, prefix, keep_vars)

    def _load_from_state_dict(self, state_dict: Mapping[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        self._count["queued"] = 0
        # Models saved before the counters became float64 hold long/bool tensors: cast them.
        for name in ("n_acted", "n_resampled", "resample_pending"):
            key = prefix + name
            value = state_dict.get(key)
            if isinstance(value, th.Tensor) and not value.is_floating_point():
                state_dict[key] = value.to(th.float64)  # type: ignore[index]
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
        # The Python mirrors take the loaded values exactly (the buffers are on the CPU: no sync).
        for name, mirror in (("n_acted", "acted"), ("n_resampled", "resampled"), ("resample_pending", "pending")):
            value = float(self._buffers[name].item())  # type: ignore[union-attr]
            self._count[mirror] = int(value) if value.is_integer() else value

    # ----- resampling ---------------------------------------------------------------
    def mark_gradient_phase(self) -> None:
        """Record that a gradient phase ran: a due resampling may happen at the next collection.

        Unsquashed (on-policy) heads also fold the acted states of the collection that just ended
        into the statistics here, once per rollout: their ``action_spread`` uses the particles the
        states were acted with. Squashed (off-policy) heads keep them queued until the statistics
        are read, a resampling check or :attr:`MAX_PENDING`: at ``train_freq=1`` a fold per step
        would cost a dozen small tensor operations per step for nothing.

        A second gradient phase in a row that begins with no acted state counted means the
        collection in between acted through a path the policy did not recognise: with
        ``resample=True`` that warns once (:data:`~sb3_pfpn.common.particle_head.NOT_COUNTED`), since
        resampling could never run.
        (One such phase is normal: off-policy algorithms act randomly before ``learning_starts``.)
        """
        count = self._count
        if count["acted"]:
            count["idle_phases"] = 0
        else:
            count["idle_phases"] += 1
            if count["idle_phases"] == 2 and self.resample and not self._flags.get("warned_not_counted"):
                self._flags["warned_not_counted"] = True
                warnings.warn(NOT_COUNTED, stacklevel=3)
        if not self.squashed:
            self.flush_statistics()
        if self._count["pending"] != 1:
            self._count["pending"] = 1
            self._set_counter("resample_pending", 1.0)

    def maybe_resample(self, optimizer: th.optim.Optimizer | None = None) -> ResamplePlan | None:
        """Resample if enabled, a gradient phase ran since the last collection, and the
        interval has passed. Call only at the start of a collection phase.

        It also attaches :meth:`floor_moments` to ``optimizer`` (once per optimizer).

        :param optimizer: optimizer whose moments of rewritten entries are set
        :return: what was rewritten, or None when no resampling was due
        """
        if optimizer is not None and not getattr(optimizer, "_sb3_pfpn_moment_floor", False):
            self.attach_moment_floor(optimizer)
        if not self._count["pending"]:
            return None
        self._count["pending"] = 0
        self._set_counter("resample_pending", 0.0)
        if not self.resample or self._count["acted"] < self.resample_interval:
            return None
        return self.resample_particles(optimizer)

    def attach_moment_floor(self, optimizer: th.optim.Optimizer) -> None:
        """Run :meth:`floor_moments` after the steps of ``optimizer`` (a step post-hook, attached once).

        :param optimizer: the optimizer holding this head's logits layer
        """
        if not isinstance(optimizer, th.optim.Optimizer):
            raise TypeError(f"attach_moment_floor needs a torch.optim.Optimizer, got {type(optimizer).__name__}")
        if getattr(optimizer, "_sb3_pfpn_moment_floor", False):
            return
        optimizer.register_step_post_hook(lambda opt, args, kwargs: self.floor_moments(opt))
        optimizer._sb3_pfpn_moment_floor = True  # type: ignore[attr-defined]  # an instance flag: a recreated optimizer gets its own hook

    @th.no_grad()
    def floor_moments(self, optimizer: th.optim.Optimizer) -> None:
        """Set the logits weight's Adam-family first moments below ``MOMENT_FLOOR`` to 0 (CPU only).

        Called after every step of the optimizer; it works on every :data:`MOMENT_FLOOR_INTERVAL`-th
        call (the first included) and returns at once on the others.

        Hidden units that are dead (ReLU output 0 in every state of a batch) give their column of
        the logits weight an exact zero gradient, so those entries of ``exp_avg`` decay
        geometrically (x0.9 per step) towards 0. On their way they pass through magnitudes where
        Adam's update ``-lr * exp_avg / denom`` has subnormal intermediates, which x86 CPUs handle
        in microcode, many times slower than normal floats: measured on the moments of a TD3 PFPN logits
        layer (60 x 256) after 1500 steps, Adam's ``addcdiv_`` took 72 µs, and 7 µs with subnormals
        flushed (``torch.set_flush_denormal``). The logits layer is ``n`` times wider
        than a Gaussian's output layer, so it has ``n`` times as many such entries.

        Flooring them changes no parameter: an update from ``|exp_avg| < 1e-30`` is at most
        ``lr * 1e-30 / eps`` (Adam's default ``eps = 1e-8``), below half a float32 ulp of any weight larger than
        ~1e-16 in magnitude, and the next moment differs from the unfloored one by less than that.
        ``tests/test_moments.py`` checks that 1000 Adam steps give bit-identical weights.
        NaN and infinite moments are left as they are. Set
        :data:`~sb3_pfpn.common.particle_head.MOMENT_FLOOR` to 0 to turn it off.

        :param optimizer: the optimizer that just stepped
        """
        calls, interval = self._count["floor_steps"], MOMENT_FLOOR_INTERVAL
        if not (isinstance(interval, int) and interval >= 1):
            raise ValueError(
                f"MOMENT_FLOOR_INTERVAL must be an integer >= 1 (optimizer steps between two floor passes), got "
                f"{interval!r}; to turn the floor off set sb3_pfpn.common.particle_head.MOMENT_FLOOR = 0"
            )
        self._count["floor_steps"] = calls + 1
        if calls % interval:
            return
        floor = MOMENT_FLOOR
        weight = self.logits_net.weight
        state = optimizer.state.get(weight)
        if not floor or not state:
            return
        exp_avg = state.get("exp_avg")
        if isinstance(exp_avg, th.Tensor) and exp_avg.device.type == "cpu" and exp_avg.shape == weight.shape:
            exp_avg.mul_(exp_avg.abs().ge_(floor))  # 1 or 0 per entry; NaN * 0 stays NaN

    def _revived_loc(self, old_loc: th.Tensor, old_log_std: th.Tensor, targets: th.Tensor, i: int) -> th.Tensor:
        """New means of the particles reviving next to ``targets`` of dimension ``i``, ``(len(targets),)``."""
        u = th.empty(targets.numel(), device=old_loc.device).uniform_(-1.0, 1.0)
        u = u + th.where(u < 0, -MIN_JITTER, MIN_JITTER)
        if self.resample_jitter is not None and self.squashed:
            # the reference's TD3/DDPG rule: a fixed jitter in tanh space, then back with atanh
            c = th.tanh(old_loc[i, targets]) + self.resample_jitter * u
            return th.atanh(c.clamp(-1.0 + ATANH_EPS, 1.0 - ATANH_EPS))
        return old_loc[i, targets] + old_log_std[i, targets].exp() * u

    @th.no_grad()
    def resample_particles(self, optimizer: th.optim.Optimizer | None = None) -> ResamplePlan:
        """Revive every dead particle next to a target particle, then reset the statistics.

        For dead particle ``(i, j)`` a target ``t`` of dimension ``i`` is drawn with probability
        proportional to its running weight sum (among live particles with
        ``resample_targets="live"``, among all with ``"all"``, the reference's PPO setting);
        ``mu[i,j] = mu[i,t] + sigma[i,t] * u`` with ``u ~ U(-1, 1)`` kept ``MIN_JITTER`` away
        from 0 (with ``resample_jitter`` on a squashed head: ``atanh(tanh(mu[i,t]) + jitter * u)``);
        ``log_sigma[i,j] = clip(log_sigma[i,t], -20, 2)``; the logits row and bias of
        ``t`` are copied to ``j`` and ``log(c + 1)`` is subtracted from both biases, ``c`` being
        the number of dead particles that chose ``t``, so the target's mass is shared between it
        and its copies. Every value is read before any is written. With ``reset_moments`` every
        revived entry gets its target's optimizer moments (``_copy_moments``).

        :param optimizer: optimizer holding this head's parameters (may be None)
        :return: what was rewritten (``plan.count`` particles)
        """
        dead = self.dead_mask()
        plan = ResamplePlan()
        if not dead.any():
            self.reset_statistics()
            return plan
        n = self.n_particles
        weight, bias = self.logits_net.weight, self.logits_net.bias
        old_loc, old_log_std = self.loc.detach().clone(), self.log_std.detach().clone()
        old_weight, old_bias = weight.detach().clone(), bias.detach().clone()
        weight_sum = self.weight_sum
        for i in range(self.action_dim):
            dead_j = th.nonzero(dead[i]).flatten()
            if dead_j.numel() == 0:
                continue
            allowed = th.ones_like(dead[i]) if self.resample_targets == "all" else ~dead[i]
            probs = th.where(allowed, weight_sum[i].clamp_min(0.0), th.zeros_like(weight_sum[i]))
            if float(probs.sum()) <= 0.0:  # degenerate statistics: uniform over the allowed particles
                probs = allowed.float()
            targets = th.multinomial(probs, dead_j.numel(), replacement=True)
            self.loc[i, dead_j] = self._revived_loc(old_loc, old_log_std, targets, i)
            self.log_std[i, dead_j] = old_log_std[i, targets].clamp(LOG_STD_MIN, LOG_STD_MAX)
            for t in targets.unique().tolist():
                copies = dead_j[targets == t]
                # c copies share the target's mass; a dead target (only with "all") loses its own share
                c = copies.numel() + 1 - int(dead[i, t])
                t_row, c_rows = i * n + t, i * n + copies
                shifted = old_bias[t_row] - float(np.log(c))
                if not dead[i, t]:
                    bias[t_row] = shifted
                    plan.rows.append(t_row)
                    plan.row_sources.append(t_row)
                weight[c_rows] = old_weight[t_row]
                bias[c_rows] = shifted
                plan.rows.extend(c_rows.tolist())
                plan.row_sources.extend([t_row] * copies.numel())
            plan.entries.extend((i, int(j)) for j in dead_j)
            plan.entry_sources.extend((i, int(t)) for t in targets)
        if optimizer is not None and self.reset_moments:
            self._copy_moments(optimizer, plan)
        self.reset_statistics()
        self._count["resampled"] += plan.count
        self._count["logged_resampled"] += plan.count
        self._set_counter("n_resampled", self._count["resampled"])
        return plan

    @th.no_grad()
    def copy_rewritten(self, source: ParticleHead, plan: ResamplePlan) -> None:
        """Copy the entries a resampling rewrote in ``source`` into this head (a target network).

        Used by actors with a Polyak-averaged target copy (TD3/DDPG): the target's rows of the
        revived particles and of their targets become the online ones, so the target never
        keeps stale logits rows for particles that moved.

        :param source: the online head that was resampled
        :param plan: what the resampling rewrote
        """
        if plan.count == 0:
            return
        rows = th.as_tensor(plan.rows, dtype=th.long)
        ent_i, ent_j = plan.entry_index()
        self.logits_net.weight[rows] = source.logits_net.weight[rows]
        self.logits_net.bias[rows] = source.logits_net.bias[rows]
        self.loc[ent_i, ent_j] = source.loc[ent_i, ent_j]
        self.log_std[ent_i, ent_j] = source.log_std[ent_i, ent_j]

    def _copy_moments(self, optimizer: th.optim.Optimizer, plan: ResamplePlan) -> None:
        """Give every revived entry its target's per-entry optimizer state; leave the targets' own alone.

        Per-entry state is every state tensor shaped like its parameter (Adam/AdamW's
        ``exp_avg``/``exp_avg_sq``/``max_exp_avg_sq``, RMSprop's ``square_avg``/``grad_avg``/
        ``momentum_buffer``, SGD's ``momentum_buffer``); per-tensor state (Adam's ``step``) is
        shared and stays. A copy then starts with its target's moments under the same bias
        correction, so its next steps are its target's (they coincide while their gradients
        do), never the amplified steps that zeroed moments give once ``step`` is large
        (docs/algorithms/pfpn.md, 'Resampling dead particles').
        """
        rows = th.as_tensor(plan.rows, dtype=th.long)
        row_src = th.as_tensor(plan.row_sources, dtype=th.long)
        ent_i, ent_j = plan.entry_index()
        src_i, src_j = plan.entry_source_index()
        targets: list[tuple[th.Tensor, tuple[th.Tensor, ...], tuple[th.Tensor, ...]]] = [
            (self.logits_net.weight, (rows,), (row_src,)),
            (self.logits_net.bias, (rows,), (row_src,)),
            (self.loc, (ent_i, ent_j), (src_i, src_j)),
        ]
        if isinstance(self.log_std, nn.Parameter):
            targets.append((self.log_std, (ent_i, ent_j), (src_i, src_j)))
        for param, dst, src in targets:
            state = optimizer.state.get(param, {})
            for value in state.values():
                if isinstance(value, th.Tensor) and value.shape == param.shape:
                    value[dst] = value[src]  # the right side is a copy: every source is read first


#: What an algorithm's ``collect_rollouts`` calls to act: off-policy ``_sample_action`` (then
#: ``predict``), on-policy ``self.policy(obs)`` (``nn.Module.__call__``), RecurrentPPO ``policy.forward``.
_ACTING_CALLS = frozenset({"_sample_action", "_wrapped_call_impl", "_call_impl", "forward", "predict"})


#: The warning of a collection that counted no acted state (:meth:`ParticleHead.mark_gradient_phase`).
NOT_COUNTED = (
    "sb3_pfpn: two gradient phases ran with no acted state counted in between, so the particle statistics are "
    "empty and resampling (resample=True) can never run. The policy counts the states that an algorithm's "
    "collect_rollouts acts on through policy(obs), policy.forward, predict or _sample_action; this algorithm acts "
    "through a path it does not recognise (a helper method called from collect_rollouts?). Fix: make the acting call "
    "from collect_rollouts itself, or count the states yourself (`with head.tracking(): ...` around the acting "
    "call, or head.observe_weights(weights)); pass resample=False if no resampling is wanted."
)

#: The counter buffers (float64, kept on the CPU).
COUNTERS: tuple[str, ...] = ("n_acted", "n_resampled", "resample_pending")


def called_from_collection(policy: object, depth: int = 8) -> bool:
    """Whether the caller chain is an SB3 algorithm's ``collect_rollouts`` acting with ``policy``.

    Acting steps inside ``learn()`` and a ``predict()`` or ``evaluate_policy`` call outside it go
    through the same policy methods; only the caller tells them apart. The check walks at most
    ``depth`` frames up (a microsecond or two per acting step) to a ``collect_rollouts`` frame whose
    ``self`` holds ``policy``, reached through the algorithm's own acting call: a callback's
    ``on_step`` (an ``EvalCallback`` evaluating inside ``learn()``) is not an acting step.

    :param policy: the policy asking
    :param depth: frames to look up
    :return: True inside an acting call of ``collect_rollouts`` of an algorithm whose ``policy`` is ``policy``
    """
    frame: FrameType | None = sys._getframe(2)
    child = ""
    for _ in range(depth):
        if frame is None:
            return False
        code = frame.f_code
        if code.co_name == "collect_rollouts" and code.co_argcount:
            algo = frame.f_locals.get(code.co_varnames[0])  # the method's ``self``
            return child in _ACTING_CALLS and getattr(algo, "policy", None) is policy
        child = code.co_name
        frame = frame.f_back
    return False


def bound_logits(logits: th.Tensor, bound: float) -> th.Tensor:
    """The weights' temperature floor ``b * tanh(l / b)`` (``logits_bound``), elementwise: any layout.

    :param logits: raw logits, any shape
    :param bound: ``b > 0``
    :return: logits in ``(-b, b)``, same shape
    """
    return th.tanh(logits / bound).mul_(bound)


def init_logits_layer(layer: nn.Linear, gain: float) -> None:
    """Orthogonal weights with ``gain`` and a zero bias (SB3's ``init_weights`` rule).

    :param layer: the logits layer
    :param gain: orthogonal gain (SB3 action heads: 0.01; the PFPN reference: 1.0)
    """
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
