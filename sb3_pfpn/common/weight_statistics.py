"""The particle head's weight statistics: which states the policy acted on, and what their weights were.

:class:`WeightStatistics` is the statistics layer of :class:`~sb3_pfpn.common.particle_head.ParticleHead`:
acted states' weights are queued while collecting (:meth:`WeightStatistics.observe` and its
variants, only inside :meth:`WeightStatistics.tracking`) and folded in one batched pass into the
running max and sum per particle (``weight_max``, ``weight_sum``, ``(m, n)`` buffers), the acted-state
counter and the logging accumulators. Every read folds the queue explicitly:
:meth:`WeightStatistics.statistics` (a snapshot for callers), :meth:`WeightStatistics.dead_mask`
(the resampling), :meth:`WeightStatistics.pop_log_stats` (SB3's logger) and ``state_dict``; the
buffers read as plain attributes lag by the queued states (attribute reads have no side effects).
:func:`called_from_collection` tells an acting step of ``collect_rollouts`` from any other call.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from types import FrameType
from typing import Any, NamedTuple

import torch as th
from torch import nn

from sb3_pfpn.common.mixture import ParticleMixture, softmax

__all__ = ["NOT_COUNTED", "WeightSnapshot", "WeightStatistics", "called_from_collection"]

#: What an algorithm's ``collect_rollouts`` calls to act: off-policy ``_sample_action`` (then
#: ``predict``), on-policy ``self.policy(obs)`` (``nn.Module.__call__``), RecurrentPPO ``policy.forward``.
_ACTING_CALLS = frozenset({"_sample_action", "_wrapped_call_impl", "_call_impl", "forward", "predict"})


#: The warning of a collection that counted no acted state
#: (:meth:`~sb3_pfpn.common.resampling.Resampling.mark_gradient_phase`).
NOT_COUNTED = (
    "sb3_pfpn: two gradient phases ran with no acted state counted in between, so the particle statistics are "
    "empty and resampling (resample=True) can never run. The policy counts the states that an algorithm's "
    "collect_rollouts acts on through policy(obs), policy.forward, predict or _sample_action; this algorithm acts "
    "through a path it does not recognise (a helper method called from collect_rollouts?). Fix: make the acting call "
    "from collect_rollouts itself, or count the states yourself (`with head.tracking(): ...` around the acting "
    "call, or head.observe_weights(weights)); pass resample=False if no resampling is wanted."
)


class WeightSnapshot(NamedTuple):
    """The folded weight statistics at one moment (:meth:`WeightStatistics.statistics`)."""

    #: Running max of each particle's weight over the acted states, ``(m, n)``.
    weight_max: th.Tensor
    #: Running sum of each particle's weight over the acted states, ``(m, n)``.
    weight_sum: th.Tensor
    #: Acted states counted since the last resampling (or reset).
    acted_states: int


class WeightStatistics(nn.Module):
    """The statistics layer of the particle head (the head registers the buffers and counters it uses)."""

    action_dim: int
    n_particles: int
    squashed: bool
    resample_threshold: float
    resample_criterion: str
    loc: th.Tensor
    log_std: th.Tensor
    weight_max: th.Tensor
    weight_sum: th.Tensor
    log_entropy_sum: th.Tensor
    log_spread_sum: th.Tensor
    log_top_sum: th.Tensor
    log_states: th.Tensor
    n_acted: th.Tensor
    _flags: dict[str, bool]
    _count: dict[str, Any]

    #: Buffers that queued acted states fold into. Read directly, they lag by :attr:`queued_states`:
    #: :meth:`statistics` (or :meth:`flush_statistics` first) gives the folded values.
    STAT_BUFFERS = ("weight_max", "weight_sum", "n_acted", "log_entropy_sum", "log_spread_sum", "log_top_sum", "log_states")
    #: A state's dimension counts as collapsed onto one particle when its top weight exceeds this.
    TOP_WEIGHT_LEVEL = 0.9
    #: Queued acted states after which :meth:`observe` folds them anyway.
    MAX_PENDING = 4096
    #: Floats the acted-state queue holds at most (4 MiB of float32): large ``m * n`` get fewer rows.
    QUEUE_FLOATS = 1 << 20

    def _set_counter(self, name: str, value: float) -> None:
        buffer = self._buffers[name]
        assert buffer is not None
        buffer.fill_(value)  # a CPU buffer: no device work, no sync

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
        phase (on-policy heads), at :meth:`statistics`, :meth:`dead_mask`, :meth:`pop_log_stats`
        or a ``state_dict``, or when the queue is full.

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

    def statistics(self) -> WeightSnapshot:
        """The statistics with every queued acted state folded in (copies, on the head's device).

        The one read of the statistics a caller needs: it folds the queue (:meth:`flush_statistics`)
        and copies the buffers, so later acting does not change the snapshot.
        """
        self.flush_statistics()
        return WeightSnapshot(
            weight_max=self.weight_max.detach().clone(),
            weight_sum=self.weight_sum.detach().clone(),
            acted_states=self._count["acted"],
        )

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
