"""The particle head's dead-particle resampling: the plan, the surgery and the optimizer-moment rule.

:class:`Resampling` is the resampling layer of :class:`~sb3_pfpn.common.particle_head.ParticleHead`,
on top of its statistics: a gradient phase arms the next collection-time check
(:meth:`Resampling.mark_gradient_phase`, :meth:`Resampling.maybe_resample`); a resampling revives
every dead particle next to a live target of its dimension, rewrites the logits layer's rows so
the target's mass is shared, and gives the rewritten entries their target's optimizer moments
(:meth:`Resampling.resample_particles`); :class:`ResamplePlan` records what was rewritten, so a
copy of the head (TD3's target actor) can mirror it (:meth:`Resampling.copy_rewritten`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import torch as th
from torch import nn

from sb3_pfpn.common.weight_statistics import NOT_COUNTED, WeightStatistics

__all__ = ["RESAMPLE_CRITERIA", "RESAMPLE_TARGETS", "ResamplePlan", "Resampling"]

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


class Resampling(WeightStatistics):
    """The resampling layer of the particle head (on top of its weight statistics)."""

    resample: bool
    resample_interval: int
    resample_targets: str
    reset_moments: bool
    resample_jitter: float | None
    logits_net: nn.Linear
    n_resampled: th.Tensor
    resample_pending: th.Tensor

    def attach_moment_floor(self, optimizer: th.optim.Optimizer) -> None:
        """Attach a per-step pass over ``optimizer``'s moments (the head's moment floor); none here.

        :param optimizer: the optimizer holding the logits layer
        """

    def mark_gradient_phase(self) -> None:
        """Record that a gradient phase ran: a due resampling may happen at the next collection.

        Unsquashed (on-policy) heads also fold the acted states of the collection that just ended
        into the statistics here, once per rollout: their ``action_spread`` uses the particles the
        states were acted with. Squashed (off-policy) heads keep them queued until the statistics
        are read, a resampling check or
        :attr:`~sb3_pfpn.common.weight_statistics.WeightStatistics.MAX_PENDING`: at ``train_freq=1``
        a fold per step would cost a dozen small tensor operations per step for nothing.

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

        It also attaches :meth:`~sb3_pfpn.common.particle_head.ParticleHead.floor_moments` to
        ``optimizer`` (once per optimizer).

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
    def copy_rewritten(self, source: Resampling, plan: ResamplePlan) -> None:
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
