"""The particle head: particle parameters, logits layer, statistics and resampling.

Owns, for ``m`` action dimensions and ``n`` particles per dimension:

- ``loc``, ``log_std``: the particles, ``(m, n)`` (``nn.Parameter``; ``log_std`` is a
  buffer when stds are not learned);
- ``logits_net``: one ``nn.Linear(latent_dim, m * n)``, row ``i * n + k`` is the
  logit of particle ``k`` of dimension ``i``;
- running statistics of the weights over the states the policy acted on
  (``weight_max``, ``weight_sum``, ``(m, n)``) and a counter of those states, all
  buffers, so they survive ``save``/``load``;
- the dead-particle resampling of the PFPN reference (spec §3).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch as th
from torch import nn

__all__ = ["ParticleHead", "even_particles", "squashed_particles"]

#: Clip of the copied log-std during resampling (reference values).
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
#: Smallest magnitude of the uniform jitter ``u`` (reference: 1e-4), so a copy never sits on its target.
MIN_JITTER = 1e-4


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
    """Particles for a ``tanh``-squashed mixture (spec §2).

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
    """

    weight_max: th.Tensor
    weight_sum: th.Tensor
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
    ) -> None:
        super().__init__()
        m, n = loc.shape
        self.action_dim, self.n_particles = m, n
        self.learn_std = learn_std
        self.resample = resample
        self.resample_interval = resample_interval
        self.resample_threshold = 0.05 / n if resample_threshold is None else resample_threshold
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
        self._tracking = False
        self._log_resampled = 0
        self._log_entropy_sum = 0.0
        self._log_entropy_count = 0

    # ----- forward and statistics ---------------------------------------------------
    def forward(self, latent: th.Tensor) -> th.Tensor:
        """Logits of the weights.

        :param latent: actor latent, ``(B, latent_dim)``
        :return: logits, ``(B, m, n)``
        """
        logits = self.logits_net(latent).view(-1, self.action_dim, self.n_particles)
        if self._tracking:
            self.update_statistics(logits)
        return logits

    @property
    def std(self) -> th.Tensor:
        """Particle stds, ``(m, n)``."""
        return self.log_std.exp()

    @contextlib.contextmanager
    def tracking(self) -> Iterator[None]:
        """Within this context every forward pass counts as acted states."""
        self._tracking = True
        try:
            yield
        finally:
            self._tracking = False

    @th.no_grad()
    def update_statistics(self, logits: th.Tensor) -> None:
        """Fold a batch of acted states into the running max / sum of the weights.

        :param logits: logits of the acted states, ``(B, m, n)``
        """
        log_w = th.log_softmax(logits, dim=-1)
        w = log_w.exp()
        th.maximum(self.weight_max, w.amax(dim=0), out=self.weight_max)
        self.weight_sum += w.sum(dim=0)
        self.n_acted += w.shape[0]
        self._log_entropy_sum += float(-(w * log_w).sum(dim=(-2, -1)).sum())
        self._log_entropy_count += w.shape[0]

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
        entropy = self._log_entropy_sum / self._log_entropy_count if self._log_entropy_count else float("nan")
        stats = {
            "dead_particles": float(self.dead_mask().sum()),
            "resampled": float(self._log_resampled),
            "resampled_total": float(self.n_resampled),
            "weight_entropy": entropy,
        }
        self._log_resampled, self._log_entropy_sum, self._log_entropy_count = 0, 0.0, 0
        return stats

    # ----- resampling ---------------------------------------------------------------
    def mark_gradient_phase(self) -> None:
        """Record that a gradient phase ran: a due resampling may happen at the next collection."""
        self.resample_pending.fill_(True)

    def maybe_resample(self, optimizer: th.optim.Optimizer | None = None) -> int:
        """Resample if enabled, a gradient phase ran since the last collection, and the
        interval has passed. Call only at the start of a collection phase.

        :param optimizer: optimizer whose moments of rewritten entries are reset
        :return: number of particles rewritten
        """
        if not bool(self.resample_pending):
            return 0
        self.resample_pending.fill_(False)
        if not self.resample or int(self.n_acted) < self.resample_interval:
            return 0
        return self.resample_particles(optimizer)

    @th.no_grad()
    def resample_particles(self, optimizer: th.optim.Optimizer | None = None) -> int:
        """Revive every dead particle next to a live one (spec §3), then reset the statistics.

        For dead particle ``(i, j)`` a live target ``t`` of dimension ``i`` is drawn with
        probability proportional to its running weight sum; ``mu[i,j] = mu[i,t] +
        sigma[i,t] * u`` with ``u ~ U(-1, 1)`` kept ``MIN_JITTER`` away from 0;
        ``log_sigma[i,j] = clip(log_sigma[i,t], -20, 2)``; the logits row and bias of ``t``
        are copied to ``j`` and ``log(c + 1)`` is subtracted from both biases, ``c`` being
        the number of dead particles that chose ``t``, so the target's mass is shared
        between it and its copies. Optimizer moments of every rewritten entry are zeroed.

        :param optimizer: optimizer holding this head's parameters (may be None)
        :return: number of particles rewritten
        """
        dead = self.dead_mask()
        n_dead = int(dead.sum())
        if n_dead == 0:
            self.reset_statistics()
            return 0
        n = self.n_particles
        weight, bias = self.logits_net.weight, self.logits_net.bias
        rows: list[int] = []  # logits rows rewritten (dead particles and their targets)
        entries: list[tuple[int, int]] = []  # (i, j) of rewritten particles
        for i in range(self.action_dim):
            dead_j = th.nonzero(dead[i]).flatten()
            if dead_j.numel() == 0:
                continue
            live = ~dead[i]
            probs = th.where(live, self.weight_sum[i].clamp_min(0.0), th.zeros_like(self.weight_sum[i]))
            if float(probs.sum()) <= 0.0:  # degenerate statistics: uniform over live particles
                probs = live.float()
            targets = th.multinomial(probs, dead_j.numel(), replacement=True)
            u = th.empty(dead_j.numel(), device=self.loc.device).uniform_(-1.0, 1.0)
            u = u + th.where(u < 0, -MIN_JITTER, MIN_JITTER)
            self.loc[i, dead_j] = self.loc[i, targets] + self.std[i, targets] * u
            self.log_std[i, dead_j] = self.log_std[i, targets].clamp(LOG_STD_MIN, LOG_STD_MAX)
            for t in targets.unique().tolist():
                copies = dead_j[targets == t]
                shift = float(np.log(copies.numel() + 1))
                t_row, c_rows = i * n + t, i * n + copies
                weight[c_rows] = weight[t_row].clone()
                bias[t_row] -= shift
                bias[c_rows] = bias[t_row].clone()
                rows.extend([t_row, *c_rows.tolist()])
            entries.extend((i, int(j)) for j in dead_j)
        if optimizer is not None:
            self._reset_moments(optimizer, rows, entries)
        self.reset_statistics()
        self.n_resampled += n_dead
        self._log_resampled += n_dead
        return n_dead

    def _reset_moments(self, optimizer: th.optim.Optimizer, rows: list[int], entries: list[tuple[int, int]]) -> None:
        """Zero every per-entry optimizer state (Adam's ``exp_avg``/``exp_avg_sq``, momenta...)
        of the rewritten logits rows and particle entries."""
        row_idx = th.as_tensor(rows, dtype=th.long)
        ent_i = th.as_tensor([e[0] for e in entries], dtype=th.long)
        ent_j = th.as_tensor([e[1] for e in entries], dtype=th.long)
        targets: list[tuple[nn.Parameter, tuple[th.Tensor, ...]]] = [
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
