"""The particle mixture: a pure-torch distribution (no SB3 import).

PFPN (Xu & Karamouzas, "Adaptive Discretization for Continuous Control using
Particle Filtering Policy Network", arXiv 2003.06959) represents the policy over
each action dimension ``i`` as a mixture over ``n`` state-independent Gaussian
particles ``N(mu[i, k], sigma[i, k])`` with state-dependent weights
``w[b, i, :] = softmax(logits[b, i, :])``. Dimensions are independent, so the
event is the whole action vector and

    log pi(a|s) = sum_i logsumexp_k( log w[b,i,k] + log N(a_i; mu[i,k], sigma[i,k]) ).

With ``squash=True`` each particle is pushed through ``tanh`` before mixing. As
``tanh`` is one bijection shared by all particles, the squashed mixture has the
density of the unsquashed mixture at ``x = atanh(a)`` times the Jacobian term
``1 / (1 - tanh(x)^2)`` per dimension.
"""

from __future__ import annotations

import math

import torch as th
import torch.nn.functional as F
from torch.distributions import Distribution, constraints, register_kl

from sb3_pfpn.common import fused
from sb3_pfpn.common.fused import tanh_log_det_jacobian

__all__ = ["ParticleMixture", "kl_particle_mixtures", "log_softmax", "scored_draw", "softmax", "tanh_log_det_jacobian"]

_EMPTY = th.Size()
#: What torch's ``Distribution`` methods accept as a shape.
_Shape = th.Size | list[int] | tuple[int, ...]


#: From this many elements on, the softmaxes over the (short) particle axis are written out:
#: torch's CPU kernels are ~4x slower than plain ops for a last dimension of ~10.
_MANUAL_SOFTMAX_NUMEL = 2048
#: Draws of at least this many particle values gather the chosen particles before drawing normals.
_GATHER_FIRST_NUMEL = 2048


_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def _version(t: th.Tensor) -> int | None:
    """The in-place version counter of ``t`` (``None`` for inference tensors, which cannot change)."""
    return None if t.is_inference() else t._version


def log_softmax(x: th.Tensor) -> th.Tensor:
    """``log_softmax`` over the last (particle) axis, fast for short axes and large batches.

    A traced module (ONNX / TorchScript export) always takes the written-out form: a size test
    would be baked in at the traced batch size, and the exported action would then differ from
    ``predict``'s at other sizes.

    :param x: logits, ``(..., n)``
    :return: normalised log-weights, same shape
    """
    if not th.jit.is_tracing() and x.numel() < _MANUAL_SOFTMAX_NUMEL:
        return F.log_softmax(x, dim=-1)
    z = x - x.detach().amax(dim=-1, keepdim=True)  # the shift does not change the value or the gradient
    return z - z.exp().sum(dim=-1, keepdim=True).log()


def softmax(x: th.Tensor) -> th.Tensor:
    """``softmax`` over the last (particle) axis, fast for short axes and large batches.

    :param x: logits, ``(..., n)``
    :return: weights, same shape (a traced module takes the written-out form, as in :func:`log_softmax`)
    """
    if not th.jit.is_tracing() and x.numel() < _MANUAL_SOFTMAX_NUMEL:
        return F.softmax(x, dim=-1)
    e = (x - x.detach().amax(dim=-1, keepdim=True)).exp()
    return e / e.sum(dim=-1, keepdim=True)


def _inverse_cdf_indices(weights: th.Tensor, sample_shape: _Shape = _EMPTY) -> th.Tensor:
    """Inverse-CDF particle indices, ``(*sample_shape, *batch, m, 1)``, from weights ``(*batch, m, n)`` (no gradient)."""
    cdf = weights.detach().cumsum(dim=-1)
    shape = th.Size(sample_shape) + cdf.shape[:-1] + (1,)
    u = th.rand(shape, dtype=cdf.dtype, device=cdf.device)
    if len(sample_shape):
        cdf = cdf.expand(*shape[:-1], cdf.shape[-1])
    # the first index whose cdf reaches u; the clamp guards the float round-off of cdf[-1] < 1
    return th.searchsorted(cdf.contiguous(), u).clamp_max_(cdf.shape[-1] - 1)


def _particle_values(loc: th.Tensor, scale: th.Tensor, idx: th.Tensor, eps: th.Tensor, n: int) -> th.Tensor:
    """``mu_k + sigma_k * eps`` of the particles ``idx`` among ``n``, ``(..., m, 1)`` (no gradient).

    Small draws (acting: a few states) broadcast the normals over every particle and keep the chosen
    one, fewer tensor operations than gathering the chosen means and stds first; large ones (a
    replay minibatch) gather first. Both give the same values.
    """
    loc, scale = loc.detach(), scale.detach()
    if idx.numel() * n < _GATHER_FIRST_NUMEL:
        return th.addcmul(loc, scale, eps).gather(-1, idx)
    shape = (*idx.shape[:-1], n)
    return th.addcmul(loc.expand(shape).gather(-1, idx), scale.expand(shape).gather(-1, idx), eps)


def _log_density_nograd(
    log_weights: th.Tensor, loc: th.Tensor, scale: th.Tensor, log_scale: th.Tensor, x: th.Tensor
) -> th.Tensor:
    """Per-dimension log-density of the unsquashed mixture at ``x`` ``(*batch, m, 1)`` -> ``(*batch, m)`` (no gradient)."""
    z = (x - loc.detach()) / scale.detach()
    # the fused passes' density (normalised log-weights: no logsumexp of them to subtract); its
    # logsumexp is written out, not torch's, whose guards cost more than the score at acting batch sizes
    _, lse = fused.particle_scores(log_weights.detach(), log_scale.detach(), z, responsibilities=False)
    return lse.squeeze(-1).sub_(_HALF_LOG_2PI)


def scored_draw(
    log_weights: th.Tensor, weights: th.Tensor, loc: th.Tensor, scale: th.Tensor, log_scale: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """A no-gradient draw of the unsquashed mixture and its exact log-density, in one pass.

    The draw of :meth:`ParticleMixture.sample` (the same values for one seed: the uniforms of
    the inverse-CDF particle draw first, then one normal per dimension); its score reuses the
    draw's weights. A function of the tensors, not a method: at one acting state the Python of a
    distribution object around the dozen small tensor operations costs as much as the operations.

    :param log_weights: normalised log-weights, ``(*batch, m, n)``
    :param weights: their ``exp``, ``(*batch, m, n)``
    :param loc: particle means, broadcastable to the weights (``(m, n)``)
    :param scale: particle stds, same
    :param log_scale: ``log(scale)``, same
    :return: the draw ``(*batch, m)`` and its log-density ``(*batch,)``
    """
    n = weights.shape[-1]
    if log_weights.shape != weights.shape or not loc.shape[-1] == scale.shape[-1] == log_scale.shape[-1] == n:
        raise ValueError(
            f"scored_draw needs log_weights and weights of one shape (*batch, m, n) and particles with n = {n} "
            f"on their last axis; got log_weights {tuple(log_weights.shape)}, weights {tuple(weights.shape)}, loc "
            f"{tuple(loc.shape)}, scale {tuple(scale.shape)}, log_scale {tuple(log_scale.shape)}"
        )
    idx = _inverse_cdf_indices(weights)
    eps = th.randn(idx.shape, dtype=weights.dtype, device=weights.device)
    x = _particle_values(loc, scale, idx, eps, n)
    return x.squeeze(-1), _log_density_nograd(log_weights, loc, scale, log_scale, x).sum(dim=-1)


class ParticleMixture(Distribution):
    """Per-dimension mixture of Gaussian particles with state-dependent weights.

    Shapes: ``logits`` is ``(*batch, m, n)`` for ``m`` action dimensions and ``n``
    particles per dimension; ``loc`` and ``scale`` broadcast to it (the PFPN
    particles are state-independent, so they are usually ``(m, n)``). The batch
    shape is ``batch``, the event shape ``(m,)``.

    :param logits: unnormalised log-weights, ``(*batch, m, n)``
    :param loc: particle means (pre-tanh when squashed), broadcastable to ``logits``
    :param scale: particle standard deviations, > 0, broadcastable to ``logits``
    :param squash: apply ``tanh`` to every particle (support ``(-1, 1)^m``)
    :param validate_args: torch's argument validation (off by default: it costs
        time on the per-step action path)
    :param log_scale: ``log(scale)`` when the caller has it (saves a ``log`` per call)
    """

    arg_constraints = {  # noqa: RUF012  (torch declares these as class attributes)
        "logits": constraints.independent(constraints.real, 2),
        "loc": constraints.real,
        "scale": constraints.positive,
    }
    has_rsample = True
    #: Clamp used before ``atanh`` when scoring a squashed action given only post-tanh.
    atanh_eps: float = 1e-6

    def __init__(
        self,
        logits: th.Tensor,
        loc: th.Tensor,
        scale: th.Tensor,
        squash: bool = False,
        validate_args: bool | None = False,
        log_scale: th.Tensor | None = None,
    ) -> None:
        if logits.dim() < 2:
            raise ValueError(f"logits must have shape (*batch, m, n), got {tuple(logits.shape)}")
        self.logits = logits
        self.loc = loc
        self.scale = scale
        self.log_scale = th.log(scale) if log_scale is None else log_scale
        self.squash = squash
        self._log_weights: th.Tensor | None = None
        self._weights: th.Tensor | None = None
        # The last no-gradient draw of :meth:`sample_scored`: (the tensor, its version, its log-density).
        self._scored: tuple[th.Tensor, int | None, th.Tensor] | None = None
        # The per-dimension weight entropy, ``(*batch, m)``, when a log_prob with gradients computed it.
        self._entropy: th.Tensor | None = None
        self.n_particles = logits.shape[-1]
        batch_shape = logits.shape[:-2]
        event_shape = logits.shape[-2:-1]
        super().__init__(batch_shape, event_shape, validate_args=validate_args)

    @constraints.dependent_property(is_discrete=False, event_dim=1)
    def support(self) -> constraints.Constraint:
        """``(-1, 1)^m`` when squashed, else ``R^m``."""
        if self.squash:
            return constraints.independent(constraints.interval(-1.0, 1.0), 1)
        return constraints.real_vector

    # ----- weights -----------------------------------------------------------------
    @property
    def log_weights(self) -> th.Tensor:
        """Normalised log-weights ``log w``, ``(*batch, m, n)`` (computed once per distribution)."""
        if self._log_weights is None:
            self._log_weights = log_softmax(self.logits)
        return self._log_weights

    @property
    def weights(self) -> th.Tensor:
        """Weights ``w = softmax(logits)``, ``(*batch, m, n)`` (computed once per distribution)."""
        if self._weights is None:
            self._weights = self.log_weights.exp()
        return self._weights

    def weight_entropy(self) -> th.Tensor:
        """Categorical entropy of the weights summed over dimensions, ``(*batch,)``.

        This is the reference implementation's "entropy" of a PFPN policy; the
        differential entropy of the mixture itself has no closed form.
        """
        if self._entropy is not None and th.is_grad_enabled():  # from a log_prob with gradients
            return self._entropy.sum(dim=-1)
        return fused.weight_entropy(self.logits).sum(dim=-1)

    # ----- densities ---------------------------------------------------------------
    def log_prob_pre_tanh(self, x: th.Tensor) -> th.Tensor:
        """Per-dimension log-density of the *unsquashed* mixture at ``x``.

        :param x: points, ``(*batch, m)``
        :return: ``logsumexp_k(log w + log N(x; mu_k, sigma_k))``, ``(*batch, m)``
        """
        # log w + log N(x; mu, sigma) = log w - log sigma - z^2 / 2 - log(2 pi) / 2
        if not th.is_grad_enabled() or not (
            self.logits.requires_grad or self.loc.requires_grad or self.log_scale.requires_grad or x.requires_grad
        ):
            # acting (no gradient): reuse the weights the draw already computed, six small ops
            return _log_density_nograd(self.log_weights, self.loc, self.scale, self.log_scale, x.unsqueeze(-1))
        # one fused pass with a closed-form backward; the weight entropy comes out of it too, for
        # the on-policy losses that ask for it next (weight_entropy)
        log_prob, self._entropy = fused.mixture_log_prob_and_entropy(self.logits, self.loc, self.log_scale, x)
        return log_prob

    def log_prob(self, value: th.Tensor) -> th.Tensor:
        """Exact log-density of an action vector.

        :param value: actions, ``(*batch, m)``; in ``(-1, 1)`` when squashed (they are
            clamped to ``1 - atanh_eps`` before ``atanh``)
        :return: log-densities, ``(*batch,)``
        """
        if self._validate_args:
            self._validate_sample(value)
        scored = self._scored
        if scored is not None and value is scored[0] and _version(value) == scored[1] and not th.is_grad_enabled():
            return scored[2]  # the draw of :meth:`sample_scored`, scored when it was drawn
        if not self.squash:
            return self.log_prob_pre_tanh(value).sum(dim=-1)
        x = th.atanh(value.clamp(-1.0 + self.atanh_eps, 1.0 - self.atanh_eps))
        return self.log_prob_from_pre_tanh(x)

    def log_prob_from_pre_tanh(self, x: th.Tensor) -> th.Tensor:
        """Log-density of the squashed action ``tanh(x)``, given ``x`` (no ``atanh``).

        :param x: pre-tanh values, ``(*batch, m)``
        :return: ``log pi(tanh(x))``, ``(*batch,)``
        """
        return (self.log_prob_pre_tanh(x) - tanh_log_det_jacobian(x)).sum(dim=-1)

    # ----- sampling ----------------------------------------------------------------
    def _expanded(self, t: th.Tensor) -> th.Tensor:
        return t.expand(self.logits.shape)

    def sample_indices(self, sample_shape: _Shape = _EMPTY) -> th.Tensor:
        """Draw a particle index per dimension (inverse-CDF draw, an exact categorical draw).

        :param sample_shape: leading sample shape
        :return: indices, ``(*sample_shape, *batch, m)``
        """
        return _inverse_cdf_indices(self.weights, sample_shape).squeeze(-1)

    def sample_pre_tanh(self, sample_shape: _Shape = _EMPTY) -> th.Tensor:
        """Draw the pre-tanh value: particle ``k ~ Cat(w)``, then ``mu_k + sigma_k * eps``.

        The uniforms of the particle draw come first, then one normal per dimension. Small draws
        (acting: a few states) broadcast that normal over every particle and keep the chosen one,
        fewer tensor operations than gathering the chosen means and stds first; large ones (a
        replay minibatch of SAC's target) gather first. Both give the same values for one seed.

        :param sample_shape: leading sample shape
        :return: samples, ``(*sample_shape, *batch, m)``
        """
        with th.no_grad():
            idx = _inverse_cdf_indices(self.weights, sample_shape)
            eps = th.randn(idx.shape, dtype=self.logits.dtype, device=self.logits.device)
            return _particle_values(self.loc, self.scale, idx, eps, self.n_particles).squeeze(-1)

    def sample(self, sample_shape: _Shape = _EMPTY) -> th.Tensor:
        """Draw actions, ``(*sample_shape, *batch, m)`` (``tanh``-ed when squashed)."""
        x = self.sample_pre_tanh(sample_shape)
        return th.tanh(x) if self.squash else x

    def sample_scored(self) -> th.Tensor:
        """:meth:`sample`, and without gradients its log-density from the same pass.

        For an unsquashed mixture outside a gradient pass (acting), :meth:`log_prob` of the returned
        tensor (unchanged in place) returns the score computed with the draw, which reuses the draw's
        weights: SB3's ``forward`` samples, then asks for the log-density of the sample. The same
        draws as :meth:`sample` for one seed.

        :return: actions, ``(*batch, m)``
        """
        if self.squash or th.is_grad_enabled():
            return self.sample()
        x, log_prob = scored_draw(self.log_weights, self.weights, self.loc, self.scale, self.log_scale)
        self._scored = (x, _version(x), log_prob)
        return x

    def rsample_with_pre_tanh(self, sample_shape: _Shape = _EMPTY, temperature: float = 1.0) -> tuple[th.Tensor, th.Tensor]:
        """Reparameterised draw: Gumbel-softmax, hard forward, straight-through backward.

        With Gumbel noise ``g`` and ``y = softmax((logits + g) / temperature)``, the one-hot
        ``h`` of ``argmax y`` is an exact categorical draw. Every particle is sampled,
        ``x_k = mu_k + sigma_k * eps_k``, and the forward value is the selected particle's,
        ``a = sum_k h_k f(x_k)`` with ``f = tanh`` when squashed (identity otherwise). The
        backward pass is that of the soft mixture ``sum_k y_k f(x_k)`` for the logits and
        ``d a / d x_k = h_k f'(x_k)`` for the particles.

        The returned pre-tanh value ``x`` equals ``sum_k h_k x_k``; its gradient is that of
        ``atanh(a)`` (the logits part divided by ``1 - a^2``), so ``log_prob_from_pre_tanh(x)``
        is the exact density of ``a`` and differentiable consistently with ``a``.

        :param sample_shape: leading sample shape
        :param temperature: Gumbel-softmax temperature (> 0; the reference uses 1)
        :return: actions ``a`` and pre-tanh values ``x``, both ``(*sample_shape, *batch, m)``
        """
        if temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        if not (th.is_grad_enabled() and self.logits.requires_grad):
            # no gradient wanted (e.g. SAC's target computation): a plain draw, no relaxation
            x = self.sample_pre_tanh(sample_shape)
            return (th.tanh(x) if self.squash else x), x
        # Gumbel noise -log(-log U) (the argmax of logits + g is an exact categorical draw), every
        # particle sampled, the selected one's value forward, the soft mixture's gradient backward:
        # one fused pass (sb3_pfpn.common.fused, closed-form backward)
        shape = th.Size(sample_shape) + self.logits.shape
        return fused.straight_through_sample(self.logits, self.loc, self.scale, shape, temperature, self.squash)

    def rsample_and_log_prob(self, temperature: float = 1.0) -> tuple[th.Tensor, th.Tensor]:
        """A reparameterised draw and its exact log-density (SAC's ``action_log_prob``).

        The values and gradients of :meth:`rsample_with_pre_tanh` followed by
        :meth:`log_prob_from_pre_tanh` (squashed) or :meth:`log_prob` (unsquashed). For squashed
        mixtures with state-independent ``(m, n)`` particles both happen in one fused pass
        (``sb3_pfpn.common.fused.squashed_sample_log_prob``; without gradients
        ``squashed_sample_log_prob_nograd``), which draws its noise in
        another order: the same seed gives other (equally distributed) draws than the two calls.

        :param temperature: Gumbel-softmax temperature (> 0; the reference uses 1)
        :return: actions ``(*batch, m)`` and log-densities ``(*batch,)``
        """
        if temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        shape = self.logits.shape[-2:]
        if self.squash and self.loc.shape == shape and self.log_scale.shape == shape:
            wants_grad = th.is_grad_enabled() and (
                self.logits.requires_grad or self.loc.requires_grad or self.log_scale.requires_grad
            )
            if not wants_grad:
                return fused.squashed_sample_log_prob_nograd(self.logits, self.loc, self.log_scale)
            if self.logits.requires_grad:
                return fused.squashed_sample_log_prob(self.logits, self.loc, self.log_scale, temperature)
        action, x = self.rsample_with_pre_tanh(temperature=temperature)
        return action, (self.log_prob_from_pre_tanh(x) if self.squash else self.log_prob_pre_tanh(x).sum(dim=-1))

    def rsample(self, sample_shape: _Shape = _EMPTY) -> th.Tensor:
        """Reparameterised actions at temperature 1, see :meth:`rsample_with_pre_tanh`."""
        return self.rsample_with_pre_tanh(sample_shape)[0]

    def deterministic_st(self) -> th.Tensor:
        """Deterministic action with a straight-through gradient (TD3/DDPG actors).

        Forward: ``f(mu[argmax w])``; backward: the gradient of ``sum_k w_k f(mu_k)`` for
        the logits (no Gumbel noise) and ``f'(mu_k)`` for the selected particle's mean.

        :return: actions, ``(*batch, m)``
        """
        if not (th.is_grad_enabled() and (self.logits.requires_grad or self.loc.requires_grad)):
            return self.mode  # no gradient wanted (acting, TD3's target actor)
        return fused.straight_through_mode(self.logits, self.loc, self.squash)

    # ----- summaries ---------------------------------------------------------------
    def mode_indices(self) -> th.Tensor:
        """Index of the highest-weight particle per dimension, ``(*batch, m)``."""
        # max's indices: the same first-maximum rule as argmax, ~40% cheaper on the CPU over a short last axis
        return self.logits.max(dim=-1).indices

    @property
    def mode(self) -> th.Tensor:
        """Deterministic action: the mean of the highest-weight particle, ``(*batch, m)``.

        As in the reference implementation, this is not the weighted mean. ``tanh``-ed when squashed.
        """
        idx = self.mode_indices().unsqueeze(-1)
        x = self._expanded(self.loc).gather(-1, idx).squeeze(-1)
        return th.tanh(x) if self.squash else x

    def deterministic(self, rule: str = "top") -> th.Tensor:
        """The deterministic action under a rule, ``(*batch, m)``.

        :param rule: ``"top"``: :attr:`mode`, the highest-weight particle's mean (the reference's);
            ``"mean"``: the weight-averaged particle action ``sum_k w_k f(mu_k)``, ``f = tanh`` when
            squashed (so it stays in ``[-1, 1]``), the identity otherwise (then it equals :attr:`mean`);
            unlike ``"top"`` it moves continuously with the weights instead of jumping between
            particles; ``"density"``: :meth:`density_mode`, the particle mean of highest mixture density
        :return: actions
        """
        if rule == "top":
            return self.mode
        if rule == "mean":
            loc = th.tanh(self.loc) if self.squash else self.loc
            return (self.weights * loc).sum(dim=-1)
        if rule == "density":
            return self.density_mode()
        raise ValueError(f"unknown deterministic rule {rule!r}; choose 'top', 'mean' or 'density'")

    def density_mode(self) -> th.Tensor:
        """The particle mean where the mixture's density is highest, per dimension, ``(*batch, m)``.

        ``argmax_j p(mu_j)`` with ``p(x) = sum_k w_k N(x; mu_k, sigma_k)``: unlike the top weight it
        counts the neighbours' mass, so a run of adjacent mid-weight particles beats a lone
        slightly heavier one. The particles are state-independent, so the ``(m, n, n)`` kernel
        ``N(mu_j; mu_k, sigma_k)`` is shared by the batch. Squashed mixtures are compared by their
        pre-tanh density and the chosen mean is ``tanh``-ed.
        """
        loc, scale = self.loc, self.scale
        if loc.dim() > 2 or scale.dim() > 2:  # state-dependent particles: a kernel per state
            loc, scale = self._expanded(loc), self._expanded(scale)
        z = (loc.unsqueeze(-1) - loc.unsqueeze(-2)) / scale.unsqueeze(-2)  # (..., m, n_j, n_k)
        kernel = th.exp(-0.5 * z * z) / scale.unsqueeze(-2)
        density = (self.weights.unsqueeze(-2) * kernel).sum(dim=-1)  # (*batch, m, n_j)
        x = self._expanded(loc).gather(-1, density.argmax(dim=-1, keepdim=True)).squeeze(-1)
        return th.tanh(x) if self.squash else x

    @property
    def mean(self) -> th.Tensor:
        """Mixture mean ``sum_k w_k mu_k``, ``(*batch, m)`` (unsquashed mixtures only)."""
        if self.squash:
            raise NotImplementedError("The mean of a tanh-squashed mixture has no closed form.")
        return (self.weights * self.loc).sum(dim=-1)

    @property
    def variance(self) -> th.Tensor:
        """Mixture variance per dimension, ``(*batch, m)`` (unsquashed mixtures only)."""
        if self.squash:
            raise NotImplementedError("The variance of a tanh-squashed mixture has no closed form.")
        w = self.weights
        second = (w * (self.scale**2 + self.loc**2)).sum(dim=-1)
        return second - self.mean**2

    def expand(self, batch_shape: _Shape, _instance: ParticleMixture | None = None) -> ParticleMixture:
        """Expand the batch shape (torch's ``Distribution.expand`` contract)."""
        shape = th.Size(batch_shape) + self.logits.shape[-2:]
        return ParticleMixture(
            self.logits.expand(shape),
            self._expanded(self.loc).expand(shape),
            self._expanded(self.scale).expand(shape),
            squash=self.squash,
            validate_args=False,
        )


@register_kl(ParticleMixture, ParticleMixture)
def kl_particle_mixtures(p: ParticleMixture, q: ParticleMixture) -> th.Tensor:
    """Matched-particle upper bound on ``KL(p || q)`` (registered with ``torch.distributions.kl``).

    The KL between two Gaussian mixtures has no closed form. Matching particle ``k`` of ``p``
    with particle ``k`` of ``q`` (the same parameter slot: the two mixtures are one policy
    before and after an update), the log-sum inequality gives, per dimension,

        KL(p_i || q_i) <= KL(w_p || w_q) + sum_k w_p,k KL(N(mu_p,k, s_p,k) || N(mu_q,k, s_q,k)),

    summed over the independent dimensions. The bound is exact when only the weights change
    and the particles are far apart, is 0 iff the parameters agree, and is smooth with a
    positive semi-definite Hessian there — what TRPO's conjugate gradient needs; constraining
    it constrains the true KL (it can only be looser). ``tanh`` squashing is a shared bijection
    and does not change the KL.

    :param p: the first mixture, batch ``(*batch,)``, ``m`` dimensions, ``n`` particles
    :param q: the second mixture, same ``m`` and ``n``
    :return: the bound, ``(*batch,)``
    """
    if p.logits.shape[-2:] != q.logits.shape[-2:] or p.squash != q.squash:
        raise ValueError(
            "The matched-particle KL needs two mixtures with the same (m, n) and squash; got "
            f"{tuple(p.logits.shape[-2:])} squash={p.squash} and {tuple(q.logits.shape[-2:])} squash={q.squash}"
        )
    log_wp, log_wq = p.log_weights, q.log_weights
    w_p = log_wp.exp()
    kl_weights = (w_p * (log_wp - log_wq)).sum(dim=-1)
    var_ratio = (p.scale / q.scale) ** 2
    kl_normal = 0.5 * (var_ratio + ((p.loc - q.loc) / q.scale) ** 2 - 1.0 - th.log(var_ratio))
    return (kl_weights + (w_p * kl_normal).sum(dim=-1)).sum(dim=-1)
