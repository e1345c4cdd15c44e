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
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import torch as th
from torch import nn

from sb3_pfpn.common.mixture import ParticleMixture

__all__ = ["RESAMPLE_TARGETS", "ParticleHead", "ResamplePlan", "even_particles", "squashed_particles"]

#: Clip of the copied log-std during resampling (reference values).
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
#: Smallest magnitude of the uniform jitter ``u`` (reference: 1e-4), so a copy never sits on its target.
MIN_JITTER = 1e-4
#: How a dead particle's target is drawn: ``"live"`` (ours) or ``"all"`` (the reference's PPO setting).
RESAMPLE_TARGETS = ("live", "all")


@dataclass
class ResamplePlan:
    """What one resampling rewrote.

    :param rows: logits-layer rows rewritten (revived particles and live targets), ``i * n + k``
    :param entries: ``(i, j)`` of the revived particles
    """

    rows: list[int] = field(default_factory=list)
    entries: list[tuple[int, int]] = field(default_factory=list)

    @property
    def count(self) -> int:
        """Number of particles revived."""
        return len(self.entries)

    def entry_index(self) -> tuple[th.Tensor, th.Tensor]:
        """The revived entries as two index tensors ``(i, j)`` for ``(m, n)`` arrays."""
        return (
            th.as_tensor([e[0] for e in self.entries], dtype=th.long),
            th.as_tensor([e[1] for e in self.entries], dtype=th.long),
        )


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
    :param resample_threshold: a particle whose running max weight stays below this is
        dead; ``None`` gives the reference's ``0.05 / n``
    :param resample_targets: ``"live"`` draws a dead particle's target among live particles
        (ours), ``"all"`` among all particles, dead ones included (the reference's PPO setting)
    :param reset_moments: zero the optimizer moments of rewritten entries (ours; the reference
        leaves them stale)
    """

    weight_max: th.Tensor
    weight_sum: th.Tensor
    log_entropy_sum: th.Tensor
    log_states: th.Tensor
    n_acted: th.Tensor
    n_resampled: th.Tensor
    resample_pending: th.Tensor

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
        self.logits_net = nn.Linear(latent_dim, m * n)
        self.loc = nn.Parameter(th.as_tensor(loc, dtype=th.float32))
        log_std = th.log(th.as_tensor(std, dtype=th.float32))
        if learn_std:
            self.log_std = nn.Parameter(log_std)
        else:
            self.register_buffer("log_std", log_std)
        self.register_buffer("weight_max", th.zeros(m, n))
        self.register_buffer("weight_sum", th.zeros(m, n))
        self.register_buffer("n_acted", th.zeros((), dtype=th.long))
        self.register_buffer("n_resampled", th.zeros((), dtype=th.long))
        # Set when a gradient phase has run since the last collection began; a due
        # resampling waits for the next collection start.
        self.register_buffer("resample_pending", th.zeros((), dtype=th.bool))
        # Logging accumulators: non-persistent buffers (they follow .to(device), are not saved).
        self.register_buffer("log_entropy_sum", th.zeros(()), persistent=False)
        self.register_buffer("log_states", th.zeros((), dtype=th.long), persistent=False)
        # Plain (non-Module) state, kept in a dict: nn.Module.__setattr__ is slow on the per-step path.
        self._flags = {"tracking": False}
        self._log = {"resampled": 0}

    # ----- forward and statistics ---------------------------------------------------
    def forward(self, latent: th.Tensor) -> th.Tensor:
        """Logits of the weights.

        :param latent: actor latent, ``(B, latent_dim)``
        :return: logits, ``(B, m, n)``
        """
        return self.logits_net(latent).view(-1, self.action_dim, self.n_particles)

    @property
    def std(self) -> th.Tensor:
        """Particle stds, ``(m, n)``."""
        return self.log_std.exp()

    @contextlib.contextmanager
    def tracking(self) -> Iterator[None]:
        """Within this context every mixture passed to :meth:`observe` counts as acted states."""
        self._flags["tracking"] = True
        try:
            yield
        finally:
            self._flags["tracking"] = False

    def observe(self, mixture: ParticleMixture) -> None:
        """Feed the statistics with a mixture's weights when inside :meth:`tracking` (else no-op).

        :param mixture: the mixture the policy is about to act with (its weights are reused)
        """
        if self._flags["tracking"]:
            self.update_statistics(mixture.weights)

    @th.no_grad()
    def update_statistics(self, weights: th.Tensor) -> None:
        """Fold a batch of acted states into the running max / sum of the weights.

        :param weights: weights of the acted states, ``(B, m, n)``
        """
        w = weights.detach()
        if w.shape[0] == 1:  # one env: skip the batch reductions
            th.maximum(self.weight_max, w[0], out=self.weight_max)
            self.weight_sum.add_(w[0])
        else:
            th.maximum(self.weight_max, w.amax(dim=0), out=self.weight_max)
            self.weight_sum.add_(w.sum(dim=0))
        self.n_acted.add_(w.shape[0])
        self.log_entropy_sum.add_(th.special.entr(w).sum())
        self.log_states.add_(w.shape[0])

    def reset_statistics(self) -> None:
        """Forget the weight statistics and the acted-state counter."""
        self.weight_max.zero_()
        self.weight_sum.zero_()
        self.n_acted.zero_()

    def dead_mask(self) -> th.Tensor:
        """Which particles are dead, ``(m, n)`` bool (all False before any acted state)."""
        if int(self.n_acted) == 0:
            return th.zeros_like(self.weight_max, dtype=th.bool)
        return self.weight_max < self.resample_threshold

    def pop_log_stats(self) -> dict[str, float]:
        """Quantities for SB3's logger since the last call, then reset those counters.

        :return: ``dead_particles`` (now), ``resampled`` (particles rewritten since the last
            call), ``resampled_total``, ``weight_entropy`` (mean over acted states, summed
            over dimensions; NaN if none)
        """
        states = int(self.log_states)
        entropy = float(self.log_entropy_sum) / states if states else float("nan")
        stats = {
            "dead_particles": float(self.dead_mask().sum()),
            "resampled": float(self._log["resampled"]),
            "resampled_total": float(self.n_resampled),
            "weight_entropy": entropy,
        }
        self._log["resampled"] = 0
        self.log_entropy_sum.zero_()
        self.log_states.zero_()
        return stats

    # ----- resampling ---------------------------------------------------------------
    def mark_gradient_phase(self) -> None:
        """Record that a gradient phase ran: a due resampling may happen at the next collection."""
        self.resample_pending.fill_(True)

    def maybe_resample(self, optimizer: th.optim.Optimizer | None = None) -> ResamplePlan | None:
        """Resample if enabled, a gradient phase ran since the last collection, and the
        interval has passed. Call only at the start of a collection phase.

        :param optimizer: optimizer whose moments of rewritten entries are reset
        :return: what was rewritten, or None when no resampling was due
        """
        if not bool(self.resample_pending):
            return None
        self.resample_pending.fill_(False)
        if not self.resample or int(self.n_acted) < self.resample_interval:
            return None
        return self.resample_particles(optimizer)

    @th.no_grad()
    def resample_particles(self, optimizer: th.optim.Optimizer | None = None) -> ResamplePlan:
        """Revive every dead particle next to a target particle, then reset the statistics.

        For dead particle ``(i, j)`` a target ``t`` of dimension ``i`` is drawn with probability
        proportional to its running weight sum (among live particles with
        ``resample_targets="live"``, among all with ``"all"``, the reference's PPO setting);
        ``mu[i,j] = mu[i,t] + sigma[i,t] * u`` with ``u ~ U(-1, 1)`` kept ``MIN_JITTER`` away
        from 0; ``log_sigma[i,j] = clip(log_sigma[i,t], -20, 2)``; the logits row and bias of
        ``t`` are copied to ``j`` and ``log(c + 1)`` is subtracted from both biases, ``c`` being
        the number of dead particles that chose ``t``, so the target's mass is shared between it
        and its copies. Every value is read before any is written. With ``reset_moments`` the
        optimizer moments of every rewritten entry are zeroed.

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
        for i in range(self.action_dim):
            dead_j = th.nonzero(dead[i]).flatten()
            if dead_j.numel() == 0:
                continue
            allowed = th.ones_like(dead[i]) if self.resample_targets == "all" else ~dead[i]
            probs = th.where(allowed, self.weight_sum[i].clamp_min(0.0), th.zeros_like(self.weight_sum[i]))
            if float(probs.sum()) <= 0.0:  # degenerate statistics: uniform over the allowed particles
                probs = allowed.float()
            targets = th.multinomial(probs, dead_j.numel(), replacement=True)
            u = th.empty(dead_j.numel(), device=self.loc.device).uniform_(-1.0, 1.0)
            u = u + th.where(u < 0, -MIN_JITTER, MIN_JITTER)
            self.loc[i, dead_j] = old_loc[i, targets] + old_log_std[i, targets].exp() * u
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
                weight[c_rows] = old_weight[t_row]
                bias[c_rows] = shifted
                plan.rows.extend(c_rows.tolist())
            plan.entries.extend((i, int(j)) for j in dead_j)
        if optimizer is not None and self.reset_moments:
            self._reset_moments(optimizer, plan)
        self.reset_statistics()
        self.n_resampled += plan.count
        self._log["resampled"] += plan.count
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

    def _reset_moments(self, optimizer: th.optim.Optimizer, plan: ResamplePlan) -> None:
        """Zero every per-entry optimizer state (Adam's ``exp_avg``/``exp_avg_sq``, momenta...)
        of the rewritten logits rows and particle entries."""
        row_idx = th.as_tensor(plan.rows, dtype=th.long)
        ent_i, ent_j = plan.entry_index()
        targets: list[tuple[th.Tensor, tuple[th.Tensor, ...]]] = [
            (self.logits_net.weight, (row_idx,)),
            (self.logits_net.bias, (row_idx,)),
            (self.loc, (ent_i, ent_j)),
        ]
        if isinstance(self.log_std, nn.Parameter):
            targets.append((self.log_std, (ent_i, ent_j)))
        for param, index in targets:
            state = optimizer.state.get(param, {})
            for value in state.values():
                if isinstance(value, th.Tensor) and value.shape == param.shape:
                    value[index] = 0.0
