"""The particle head: the particles and the logits layer, on top of the statistics and resampling layers.

Owns, for ``m`` action dimensions and ``n`` particles per dimension:

- ``loc``, ``log_std``: the particles, ``(m, n)`` (``nn.Parameter``; ``log_std`` is a
  buffer when stds are not learned), placed by :mod:`sb3_pfpn.common.particle_layout`;
- ``logits_net``: one ``nn.Linear(latent_dim, m * n)``, row ``i * n + k`` is the
  logit of particle ``k`` of dimension ``i``;
- running statistics of the weights over the states the policy acted on
  (``weight_max``, ``weight_sum``, ``(m, n)``) and a counter of those states, all
  buffers, so they survive ``save``/``load`` (:mod:`sb3_pfpn.common.weight_statistics`);
- the dead-particle resampling of the PFPN reference implementation
  (:mod:`sb3_pfpn.common.resampling`; docs: algorithms/pfpn) and the optimizer-moment floor.

The names of those modules are importable from here too, as they were before the split.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from torch import nn

from sb3_pfpn.common.particle_layout import (
    bound_logits,
    even_particles,
    init_logits_layer,
    shape_logits,
    squashed_particles,
)
from sb3_pfpn.common.resampling import (
    ATANH_EPS,
    LOG_STD_MAX,
    LOG_STD_MIN,
    MIN_JITTER,
    RESAMPLE_CRITERIA,
    RESAMPLE_TARGETS,
    ResamplePlan,
    Resampling,
)
from sb3_pfpn.common.weight_statistics import NOT_COUNTED, called_from_collection

__all__ = [
    "ATANH_EPS",
    "COUNTERS",
    "DETERMINISTIC_ACTIONS",
    "LOG_STD_MAX",
    "LOG_STD_MIN",
    "MIN_JITTER",
    "MOMENT_FLOOR",
    "MOMENT_FLOOR_INTERVAL",
    "NOT_COUNTED",
    "RESAMPLE_CRITERIA",
    "RESAMPLE_TARGETS",
    "ParticleHead",
    "ResamplePlan",
    "bound_logits",
    "called_from_collection",
    "even_particles",
    "init_logits_layer",
    "squashed_particles",
]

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


class ParticleHead(Resampling):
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
    :param logits_bound: the weights' temperature floor ``b * tanh(l / b)`` (``None``: unbounded)
    :param ordinal: Tang & Agrawal's ordinal logits over the particles in their initial order
        (:func:`~sb3_pfpn.common.particle_layout.ordinal_logits`; ``False``: the reference's
        plain softmax)
    """

    # (the buffers' annotations are WeightStatistics' and Resampling's)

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
        ordinal: bool = False,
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
        self.ordinal = bool(ordinal)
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
            + ("ordinal=True, " if self.ordinal else "")
            + resample
        )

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
        if self.logits_bound is None and not self.ordinal:  # the reference's logits: no call on the acting path
            return logits
        return shape_logits(logits, self.logits_bound, self.ordinal)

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
        if self.logits_bound is None and not self.ordinal:
            return logits
        return shape_logits(logits, self.logits_bound, self.ordinal, dim=0)

    @property
    def std(self) -> th.Tensor:
        """Particle stds, ``(m, n)``."""
        return self.log_std.exp()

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


#: The counter buffers (float64, kept on the CPU).
COUNTERS: tuple[str, ...] = ("n_acted", "n_resampled", "resample_pending")
