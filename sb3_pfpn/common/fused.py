"""Fused forward/backward passes of the particle mixture (pure torch, no SB3 import).

The mixture's tensors are ``(*batch, m, n)`` with a short particle axis ``n`` (10 by default).
Written with ordinary tensor operations, each of ``log_prob``, the weight entropy, the
Gumbel-softmax straight-through draw and the TD3 straight-through action builds a graph of 10-30
autograd nodes whose backward passes include several reductions over that short last axis, which
are slow on the CPU (a reduction over ``n = 10`` costs as much as several elementwise passes).
Their gradients have short closed forms, so each is one :class:`torch.autograd.Function` here:
the same values, the same gradients (``tests/test_fused.py`` checks both against the plain
autograd formulas and with ``torch.autograd.gradcheck``), about half the time.

Closed forms used (per action dimension ``i``; ``w = softmax(logits)``; ``z_k = (x - mu_k) / sigma_k``;
``r = softmax_k(log w_k - log sigma_k - z_k^2 / 2)``, the particles' responsibilities for ``x``):

- ``log p(x) = logsumexp_k(logits_k - log sigma_k - z_k^2 / 2) - logsumexp_k(logits_k) - log(2 pi) / 2``
  (written once, in :func:`particle_scores`, which every scoring pass calls);
  ``d/d logits_k = r_k - w_k``, ``d/d mu_k = r_k z_k / sigma_k``, ``d/d log sigma_k = r_k (z_k^2 - 1)``,
  ``d/dx = -sum_k r_k z_k / sigma_k``.
- ``H(w) = -sum_k w_k log w_k``; ``d/d logits_k = -w_k (log w_k + H)`` (``mixture_log_prob_and_entropy``
  computes both from one softmax).
- Straight-through draw with soft weights ``y = softmax((logits + g) / T)`` and values ``f_k``:
  ``d/d logits_k (sum_k y_k f_k) = y_k (f_k - sum_j y_j f_j) / T``.

All functions are once differentiable (no higher-order gradients; none of the algorithms needs them).
"""

from __future__ import annotations

import math
from typing import Any

import torch as th
from torch.autograd.function import FunctionCtx, once_differentiable

__all__ = [
    "mixture_log_prob",
    "mixture_log_prob_and_entropy",
    "particle_major",
    "particle_major_noise",
    "particle_scores",
    "squashed_mode",
    "squashed_sample_log_prob",
    "squashed_sample_log_prob_nograd",
    "squashed_sample_log_prob_nograd_pm",
    "squashed_sample_log_prob_pm",
    "straight_through_mode",
    "straight_through_sample",
    "tanh_log_det_jacobian",
    "weight_entropy",
]

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


def _softmax_parts(x: th.Tensor, dim: int = -1, inplace: bool = False, normalise: bool = True) -> tuple[th.Tensor, th.Tensor]:
    """``softmax(x)`` over ``dim`` and ``logsumexp(x)`` with ``dim`` kept, from one ``exp``.

    Where every entry is ``-inf`` (a density whose particles all underflow) the logsumexp is
    ``-inf``, as torch's: the shift is floored at the lowest float, so it never subtracts ``-inf``
    from ``-inf`` (a NaN). ``inplace``: written into ``x`` (a tensor the caller owns);
    ``normalise=False``: the first tensor is left ``exp(x - max)``, unnormalised (one division saved).
    """
    shift = x.amax(dim=dim, keepdim=True).clamp_min_(th.finfo(x.dtype).min)
    e = (x.sub_(shift) if inplace else x - shift).exp_()
    total = e.sum(dim=dim, keepdim=True)
    return (e.div_(total) if normalise else e), total.log_().add_(shift)


def particle_scores(
    logits: th.Tensor, log_scale: th.Tensor, z: th.Tensor, dim: int = -1, responsibilities: bool = True
) -> tuple[th.Tensor | None, th.Tensor]:
    """The mixture's log-density, written once: every pass that scores a point calls this.

    ``s_k = logits_k - log sigma_k - z_k^2 / 2`` is ``log(w_k N(x; mu_k, sigma_k))`` plus
    ``logsumexp_k(logits_k) + log(2 pi) / 2``, so
    ``log p(x) = logsumexp_k(s_k) - logsumexp_k(logits_k) - log(2 pi) / 2`` (with normalised
    log-weights as ``logits`` the middle term is 0). Callers: :func:`mixture_log_prob_and_entropy`,
    SAC's fused draw (:func:`squashed_sample_log_prob`), its no-gradient twin and the acting
    score (``sb3_pfpn.common.mixture.scored_draw``).

    :param logits: unnormalised log-weights, particles on ``dim``
    :param log_scale: the particles' log-stds, broadcastable to ``logits``
    :param z: the standardised point ``(x - mu_k) / sigma_k``, broadcastable to ``logits``
    :param dim: the particle axis
    :param responsibilities: also return ``r = softmax_k(s_k)`` (the particles' responsibilities
        for ``x``, what every gradient of the density is made of); else None, one division saved
    :return: ``r`` (or None) and ``logsumexp_k(s_k)`` with ``dim`` kept
    """
    base = logits - log_scale
    # in place where z adds no batch axes (the fused passes); a sample batch of points broadcasts
    scores = base.addcmul_(z, z, value=-0.5) if z.shape == base.shape else th.addcmul(base, z, z, value=-0.5)
    r, lse = _softmax_parts(scores, dim, inplace=True, normalise=responsibilities)
    return (r if responsibilities else None), lse


def tanh_log_det_jacobian(x: th.Tensor) -> th.Tensor:
    """``log(1 - tanh(x)^2)`` in the stable form ``2 (log 2 - x - softplus(-2x))``.

    :param x: pre-tanh values, any shape
    :return: the log-Jacobian of ``tanh`` at ``x``, same shape
    """
    return 2.0 * (_LOG_2 - x - th.nn.functional.softplus(-2.0 * x))


def _reduce_to(grad: th.Tensor, like: th.Tensor) -> th.Tensor:
    """Sum a gradient over the dimensions ``like`` was broadcast along."""
    return grad if grad.shape == like.shape else grad.sum_to_size(like.shape)


def _scatter_to(values: th.Tensor, index: th.Tensor, shape: th.Size, like: th.Tensor) -> th.Tensor:
    """Put ``values`` ``(*batch, m)`` at particle ``index`` ``(*batch, m, 1)`` of ``shape`` and sum to ``like``'s shape.

    For state-independent particles (``like`` is ``(m, n)``) this is one ``index_add_`` into ``m * n``
    entries instead of a ``(*batch, m, n)`` zero tensor, a scatter and a reduction over the batch (on the CPU;
    CUDA keeps the scatter, which stays deterministic).
    """
    m, n = shape[-2], shape[-1]
    if like.shape == (m, n) and values.device.type == "cpu":  # index_add_ is not deterministic on CUDA
        slots = (index.squeeze(-1) + th.arange(0, m * n, n, device=index.device)).reshape(-1)  # flat (i, k)
        out = th.zeros(m * n, dtype=values.dtype, device=values.device)
        return out.index_add_(0, slots, values.reshape(-1)).view(m, n)
    hit = th.zeros(shape, dtype=values.dtype, device=values.device).scatter_(-1, index, values.unsqueeze(-1))
    return _reduce_to(hit, like)


class _MixtureLogProbEntropy(th.autograd.Function):
    @staticmethod
    def forward(
        ctx: Any, logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, x: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        w, lse = _softmax_parts(logits)
        log_w = logits - lse
        entropy = (w * log_w).sum(dim=-1).neg_()
        z = (x.unsqueeze(-1) - loc) * (-log_scale).exp()
        r, lse_joint = particle_scores(logits, log_scale, z)
        ctx.save_for_backward(w, log_w, entropy, r, z, log_scale, loc)
        ctx.shapes = (logits.shape, x.shape)
        return (lse_joint - lse).squeeze(-1) - _HALF_LOG_2PI, entropy

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: th.Tensor, grad_entropy: th.Tensor) -> tuple[th.Tensor | None, ...]:
        w, log_w, entropy, r, z, log_scale, loc = ctx.saved_tensors
        g = grad.unsqueeze(-1)
        gr = g * r
        logits_shape, x_shape = ctx.shapes
        grad_logits = None
        if ctx.needs_input_grad[0]:  # g (r - w) from the density, -g_H w (log w + H) from the entropy
            weight_part = th.addcmul(g, grad_entropy.unsqueeze(-1), log_w + entropy.unsqueeze(-1))
            grad_logits = (gr - w * weight_part).sum_to_size(logits_shape)
        grz = gr * z * (-log_scale).exp()
        grad_loc = _reduce_to(grz, loc) if ctx.needs_input_grad[1] else None
        grad_log_scale = _reduce_to(th.addcmul(-gr, gr * z, z), log_scale) if ctx.needs_input_grad[2] else None
        grad_x = (-grz.sum(dim=-1)).sum_to_size(x_shape) if ctx.needs_input_grad[3] else None
        return grad_logits, grad_loc, grad_log_scale, grad_x


def mixture_log_prob_and_entropy(
    logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, x: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """:func:`mixture_log_prob` and :func:`weight_entropy` in one pass (one softmax of the logits).

    On-policy losses need both of the same mixture (PPO's, A2C's and TRPO's ``evaluate_actions``);
    an unused entropy costs a few elementwise operations.

    :param logits: unnormalised log-weights, ``(*batch, m, n)``
    :param loc: particle means, broadcastable to ``logits``
    :param log_scale: particle log-stds, broadcastable to ``logits``
    :param x: points, ``(*batch, m)``
    :return: the per-dimension log-density at ``x`` and the weights' entropy, ``(*batch, m)`` each
    """
    return _MixtureLogProbEntropy.apply(logits, loc, log_scale, x)


def mixture_log_prob(logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, x: th.Tensor) -> th.Tensor:
    """Per-dimension log-density of the (unsquashed) mixture at ``x``.

    :param logits: unnormalised log-weights, ``(*batch, m, n)``
    :param loc: particle means, broadcastable to ``logits``
    :param log_scale: particle log-stds, broadcastable to ``logits``
    :param x: points, ``(*batch, m)``
    :return: ``logsumexp_k(log w_k + log N(x; mu_k, sigma_k))``, ``(*batch, m)``
    """
    return _MixtureLogProbEntropy.apply(logits, loc, log_scale, x)[0]  # the entropy costs a few elementwise ops


class _WeightEntropy(th.autograd.Function):
    @staticmethod
    def forward(ctx: FunctionCtx, logits: th.Tensor) -> th.Tensor:
        w, lse = _softmax_parts(logits)
        log_w = logits - lse
        entropy = -(w * log_w).sum(dim=-1)
        ctx.save_for_backward(w, log_w, entropy)
        return entropy

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: th.Tensor) -> th.Tensor:
        w, log_w, entropy = ctx.saved_tensors
        return -(grad * entropy).unsqueeze(-1) * w - grad.unsqueeze(-1) * w * log_w


def weight_entropy(logits: th.Tensor) -> th.Tensor:
    """Categorical entropy of ``softmax(logits)`` per dimension.

    :param logits: ``(*batch, m, n)``
    :return: ``-sum_k w_k log w_k``, ``(*batch, m)``
    """
    return _WeightEntropy.apply(logits)


class _StraightThroughSample(th.autograd.Function):
    @staticmethod
    def forward(
        ctx: Any,
        logits: th.Tensor,
        loc: th.Tensor,
        scale: th.Tensor,
        shape: th.Size,
        temperature: float,
        squash: bool,
    ) -> tuple[th.Tensor, th.Tensor]:
        dtype, device = logits.dtype, logits.device
        # Gumbel noise -log(-log U), then the particles' eps: the same draws, in the same order, as
        # the plain formulation (tests replay them)
        u = th.rand(shape, dtype=dtype, device=device).clamp_min_(th.finfo(dtype).tiny)
        scores = logits - u.log_().neg_().log_()  # in place: u is not needed again
        # one max gives both the draw (argmax of logits + g) and the softmax's shift (T > 0 keeps the argmax)
        top, k = scores.max(dim=-1, keepdim=True)
        eps = th.randn(shape, dtype=dtype, device=device)
        x_all = th.addcmul(loc, scale, eps)
        f_all = th.tanh(x_all) if squash else x_all
        x = x_all.gather(-1, k).squeeze(-1)
        action = f_all.gather(-1, k).squeeze(-1)
        e = (scores - top).exp_() if temperature == 1.0 else ((scores - top) / temperature).exp_()
        y = e.div_(e.sum(dim=-1, keepdim=True))  # softmax((logits + g) / T)
        centred = f_all - (y * f_all).sum(dim=-1, keepdim=True)  # f_k - sum_j y_j f_j
        ctx.save_for_backward(y, centred, k, eps.gather(-1, k), action, loc, scale)
        ctx.temperature, ctx.squash, ctx.shape = temperature, squash, shape
        return action, x

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad_action: th.Tensor, grad_x: th.Tensor) -> tuple[th.Tensor | None, ...]:
        y, centred, k, eps_k, action, loc, scale = ctx.saved_tensors
        if ctx.squash:
            slope = 1.0 - action * action  # d a / d x = 1 - tanh^2
            # x's logits gradient is that of atanh(a): the soft part divided by 1 - a^2
            soft = grad_action + grad_x / slope.clamp_min(1e-6)
            particle = grad_action * slope + grad_x
        else:
            soft = particle = grad_action + grad_x
        grad_logits = soft.unsqueeze(-1) * y * centred
        if ctx.temperature != 1.0:
            grad_logits = grad_logits / ctx.temperature
        grad_loc = grad_scale = None
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:
            # only the selected particle's sample carries the forward value: d x / d mu_k = h_k
            # (and d x / d sigma_k = h_k eps_k)
            grad_loc = _scatter_to(particle, k, ctx.shape, loc) if ctx.needs_input_grad[1] else None
            grad_scale = _scatter_to(particle * eps_k.squeeze(-1), k, ctx.shape, scale) if ctx.needs_input_grad[2] else None
        return grad_logits, grad_loc, grad_scale, None, None, None


def straight_through_sample(
    logits: th.Tensor, loc: th.Tensor, scale: th.Tensor, shape: th.Size, temperature: float, squash: bool
) -> tuple[th.Tensor, th.Tensor]:
    """Gumbel-softmax straight-through draw, hard forward (see ``ParticleMixture.rsample_with_pre_tanh``).

    :param logits: ``(*batch, m, n)``
    :param loc: particle means (pre-tanh), broadcastable to ``shape``
    :param scale: particle stds, broadcastable to ``shape``
    :param shape: ``sample_shape + logits.shape``
    :param temperature: Gumbel-softmax temperature, > 0
    :param squash: apply ``tanh`` to every particle
    :return: the action ``a`` and the pre-tanh value ``x``, ``shape[:-1]`` each
    """
    return _StraightThroughSample.apply(logits, loc, scale, shape, temperature, squash)


class _StraightThroughMode(th.autograd.Function):
    # Forward: the action and the weight-averaged value ``mean = sum_k w_k f_k``; backward:
    # ``d a / d logits_k = w_k (f_k - mean)`` as ``e_k (f_k - mean) / s`` from the unnormalised
    # ``e_k = exp(logits_k - max)`` and ``s = sum_k e_k``. Three full-size tensors in all (``e``,
    # ``e * f`` and the gradient) instead of five: inside ``train()`` each fresh full-size tensor
    # costs more than its arithmetic.
    @staticmethod
    def forward(ctx: Any, logits: th.Tensor, loc: th.Tensor, squash: bool) -> th.Tensor:
        # one max gives the selected particle (the first maximum, as argmax) and the softmax's shift
        top, k = logits.max(dim=-1, keepdim=True)
        e = (logits - top).exp_()
        s = e.sum(dim=-1, keepdim=True)
        f = th.tanh(loc) if squash else loc
        mean = (e * f).sum(dim=-1, keepdim=True).div_(s)
        action = f.expand(logits.shape).gather(-1, k).squeeze(-1)
        ctx.save_for_backward(e, s, mean, f, k, action, loc)
        ctx.squash, ctx.shape = squash, logits.shape
        return action

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor | None, ...]:
        e, s, mean, f, k, action, loc = ctx.saved_tensors
        grad_logits = None
        if ctx.needs_input_grad[0]:
            grad_logits = (f - mean).mul_(e).mul_(grad.unsqueeze(-1) / s)
        grad_loc = None
        if ctx.needs_input_grad[1]:
            particle = th.addcmul(grad, grad * action, action, value=-1.0) if ctx.squash else grad  # g (1 - a^2)
            grad_loc = _scatter_to(particle, k, ctx.shape, loc)
        return grad_logits, grad_loc, None


def straight_through_mode(logits: th.Tensor, loc: th.Tensor, squash: bool) -> th.Tensor:
    """``f(mu[argmax w])`` with the gradient of ``sum_k w_k f(mu_k)`` for the logits (TD3/DDPG actors).

    :param logits: ``(*batch, m, n)``
    :param loc: particle means (pre-tanh), broadcastable to ``logits``
    :param squash: ``f = tanh`` (else identity)
    :return: actions, ``(*batch, m)``
    """
    return _StraightThroughMode.apply(logits, loc, squash)


def squashed_mode(logits: th.Tensor, loc: th.Tensor) -> th.Tensor:
    """``tanh(mu[argmax w])`` without a gradient path (``ParticleMixture(..., squash=True).mode``).

    :param logits: ``(*batch, m, n)``
    :param loc: pre-tanh particle means, broadcastable to ``logits``
    :return: actions, ``(*batch, m)``
    """
    # max's indices: the first maximum, as argmax, and cheaper on the CPU over a short last axis
    k = logits.max(dim=-1, keepdim=True).indices  # an index: no gradient path through the logits
    return loc.detach().expand(logits.shape).gather(-1, k).squeeze(-1).tanh_()


# ----- SAC's actor path: one squashed draw and its log-density in a particle-major layout -------
#
# ``action_log_prob`` of a squashed (SAC-family) actor draws with the straight-through estimator and
# scores the draw with the exact density. Done as two functions on ``(B, m, n)`` tensors it takes
# ~150 tensor operations, a dozen of them reductions over the short particle axis (each several
# times slower than an elementwise pass on the CPU) and many broadcasts of the ``(m, n)``
# particles over a short inner axis (as slow). One function in the ``(n, m, B)`` layout shares the
# intermediate values of the draw and the density, turns every particle reduction into
# elementwise passes over contiguous ``(m, B)`` slabs and broadcasts the particles as scalars over
# the batch axis: ~60 operations, each as fast as a plain elementwise pass.


def particle_major(logits: th.Tensor) -> th.Tensor:
    """``logits`` ``(*batch, m, n)`` as a contiguous ``(n, m, B)`` tensor (a differentiable copy).

    :param logits: ``(*batch, m, n)``
    :return: ``(n, m, B)`` with ``B = prod(batch)``
    """
    m, n = logits.shape[-2], logits.shape[-1]
    return logits.reshape(-1, m, n).permute(2, 1, 0).contiguous()


def particle_major_noise(
    batch: int, m: int, n: int, dtype: th.dtype = th.float32, device: th.device | str = "cpu"
) -> tuple[th.Tensor, th.Tensor]:
    """The noise :func:`squashed_sample_log_prob` draws, in its order: uniforms, then normals, ``(n, m, B)`` each.

    :param batch: flattened batch size ``B``
    :param m: action dimensions
    :param n: particles per dimension
    :param dtype: floating dtype
    :param device: device
    :return: ``u`` (the Gumbel noise is ``-log(-log u)``) and ``eps`` (the particles' normal draws)
    """
    u = th.rand(n, m, batch, dtype=dtype, device=device)
    eps = th.randn(n, m, batch, dtype=dtype, device=device)
    return u, eps


def _particles(loc: th.Tensor, log_scale: th.Tensor, lt: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """``(m, n)`` particles as ``(n, m, 1)`` views, after checking they fit ``lt`` ``(n, m, B)``."""
    n, m = lt.shape[0], lt.shape[1]
    if lt.dim() != 3 or loc.shape != (m, n) or log_scale.shape != (m, n):
        raise ValueError(
            f"the fused SAC draw needs particle-major logits (n, m, B) and state-independent (m, n) particles; "
            f"got logits {tuple(lt.shape)}, loc {tuple(loc.shape)}, log_scale {tuple(log_scale.shape)}"
        )
    return loc.t().unsqueeze(-1), log_scale.t().unsqueeze(-1)


class _SquashedSampleLogProb(th.autograd.Function):
    @staticmethod
    def forward(
        ctx: Any,
        lt: th.Tensor,
        loc: th.Tensor,
        log_scale: th.Tensor,
        temperature: float,
        u: th.Tensor,
        eps: th.Tensor,
        owned: bool,
    ) -> tuple[th.Tensor, th.Tensor]:
        m = lt.shape[1]
        mu, lsd = _particles(loc, log_scale, lt)
        sigma, inv_sigma = lsd.exp(), (-lsd).exp()
        if not owned:  # the caller's noise stays as it was
            u, eps = u.clone(), eps.clone()
        # the draw: Gumbel-max particle index (g = -log(-log u); u = 0 gives g = -inf, never
        # selected, the limit of the draw), every particle sampled, the selected one forward
        scores = u.log_().neg_().log_().neg_().add_(lt)  # in u's buffer
        top, k = scores.max(dim=0, keepdim=True)  # (1, m, B); T > 0 keeps the argmax
        sigma_eps_k = eps.gather(0, k).mul_(sigma.expand_as(eps).gather(0, k))
        x_all = eps.mul_(sigma).add_(mu)  # in eps's buffer
        x = x_all.gather(0, k)
        f_all = x_all.tanh_()
        action = f_all.gather(0, k)
        e = scores.sub_(top) if temperature == 1.0 else scores.sub_(top).div_(temperature)
        e = e.exp_()  # the soft weights y = e / sum(e) = softmax((logits + g) / T), never normalised here
        inv_total = e.sum(dim=0, keepdim=True).reciprocal_()
        centred = f_all.sub_((e * f_all).sum(dim=0, keepdim=True).mul_(inv_total))  # f_k - sum_j y_j f_j
        # the density of the draw: log sum_k w_k N(x; mu_k, sigma_k) - log(1 - tanh(x)^2)
        z = (x - mu).mul_(inv_sigma)
        r, lse_joint = particle_scores(lt, lsd, z, dim=0)  # r: the responsibilities
        w, lse = _softmax_parts(lt, dim=0)
        log_p = lse_joint.sub_(lse).sub_(tanh_log_det_jacobian(x))
        log_prob = log_p.sum(dim=1).view(-1).sub_(m * _HALF_LOG_2PI)
        ctx.save_for_backward(e, inv_total, centred, k, sigma_eps_k, action, r, w, z, inv_sigma)
        ctx.temperature = temperature
        return action.squeeze(0).t(), log_prob

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad_action: th.Tensor, grad_log_prob: th.Tensor) -> tuple[th.Tensor | None, ...]:
        e, inv_total, centred, k, sigma_eps_k, action, r, w, z, inv_sigma = ctx.saved_tensors
        ga = grad_action.t().unsqueeze(0)  # (1, m, B)
        g = grad_log_prob.view(1, 1, -1)
        # d log pi / d x: the mixture's -sum_k r_k z_k / sigma_k and the Jacobian's +2 tanh(x)
        rz = r * z
        rzs = rz * inv_sigma
        gx = rzs.sum(dim=0, keepdim=True).neg_().add_(action, alpha=2.0).mul_(g)
        slope = 1.0 - action * action
        # x's logits gradient is that of atanh(a) (the soft part divided by 1 - a^2); the selected
        # particle carries the action's and x's gradients
        soft = (gx / slope.clamp_min(1e-6)).add_(ga).mul_(inv_total)  # times 1 / sum(e): y = e / sum(e)
        if ctx.temperature != 1.0:
            soft = soft.div_(ctx.temperature)
        particle = th.addcmul(gx, ga, slope)
        grad_lt = None
        if ctx.needs_input_grad[0]:  # (no in-place writes into saved tensors: a retained graph may run this again)
            grad_lt = (centred * e).mul_(soft).add_((r - w).mul_(g))  # + the density's d/d logits_k = r_k - w_k
        grad_loc = grad_log_scale = None
        if ctx.needs_input_grad[1]:  # d log p / d mu_k = r_k z_k / sigma_k (x fixed), plus the selected particle's
            grad_loc = rzs.mul_(g).scatter_add_(0, k, particle).sum(dim=2).t()
        if ctx.needs_input_grad[2]:  # d log p / d log sigma_k = r_k (z_k^2 - 1), plus sigma_k eps_k for the selected
            gls = th.addcmul(r.neg(), rz, z).mul_(g).scatter_add_(0, k, particle.mul_(sigma_eps_k))
            grad_log_scale = gls.sum(dim=2).t()
        return grad_lt, grad_loc, grad_log_scale, None, None, None, None


def squashed_sample_log_prob_pm(
    lt: th.Tensor,
    loc: th.Tensor,
    log_scale: th.Tensor,
    temperature: float = 1.0,
    noise: tuple[th.Tensor, th.Tensor] | None = None,
) -> tuple[th.Tensor, th.Tensor]:
    """:func:`squashed_sample_log_prob` on particle-major logits ``(n, m, B)`` (``ParticleHead.particle_major_logits``).

    :param lt: logits, ``(n, m, B)``
    :param loc: pre-tanh particle means, ``(m, n)``
    :param log_scale: particle log-stds, ``(m, n)``
    :param temperature: Gumbel-softmax temperature, > 0
    :param noise: ``(u, eps)`` to use instead of fresh draws, ``(n, m, B)`` each
    :return: actions ``(B, m)`` and log-densities ``(B,)``
    """
    n, m, batch = lt.shape
    owned = noise is None
    if noise is None:
        noise = particle_major_noise(batch, m, n, lt.dtype, lt.device)
    return _SquashedSampleLogProb.apply(lt, loc, log_scale, temperature, *noise, owned)


def squashed_sample_log_prob(
    logits: th.Tensor,
    loc: th.Tensor,
    log_scale: th.Tensor,
    temperature: float = 1.0,
    noise: tuple[th.Tensor, th.Tensor] | None = None,
) -> tuple[th.Tensor, th.Tensor]:
    """SAC's actor draw in one pass: the straight-through draw of a squashed mixture and its exact log-density.

    The values and gradients of ``straight_through_sample(..., squash=True)`` followed by
    ``mixture_log_prob`` at the pre-tanh draw minus the ``tanh`` log-Jacobian, summed over the
    dimensions (``ParticleMixture.rsample_with_pre_tanh`` then ``log_prob_from_pre_tanh``), for
    state-independent particles. The noise is drawn in the ``(n, m, B)`` layout
    (:func:`particle_major_noise`), so the same seed gives other draws than those two functions.

    :param logits: ``(*batch, m, n)``
    :param loc: pre-tanh particle means, ``(m, n)``
    :param log_scale: particle log-stds, ``(m, n)``
    :param temperature: Gumbel-softmax temperature, > 0
    :param noise: ``(u, eps)`` to use instead of fresh draws, ``(n, m, B)`` each (tests replay with it)
    :return: actions in ``(-1, 1)``, ``(*batch, m)``, and their log-densities, ``(*batch,)``
    """
    batch, m = logits.shape[:-2], logits.shape[-2]
    action, log_prob = squashed_sample_log_prob_pm(particle_major(logits), loc, log_scale, temperature, noise)
    return action.reshape(*batch, m), log_prob.view(batch)


@th.no_grad()
def squashed_sample_log_prob_nograd_pm(
    lt: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, noise: tuple[th.Tensor, th.Tensor] | None = None
) -> tuple[th.Tensor, th.Tensor]:
    """:func:`squashed_sample_log_prob_nograd` on particle-major logits ``(n, m, B)``.

    :param lt: logits, ``(n, m, B)``
    :param loc: pre-tanh particle means, ``(m, n)``
    :param log_scale: particle log-stds, ``(m, n)``
    :param noise: ``(u, eps)`` to use instead of fresh draws, ``(B, m)`` each (drawn in that order)
    :return: actions ``(B, m)`` and log-densities ``(B,)``
    """
    n, m, batch = lt.shape
    mu, lsd = _particles(loc, log_scale, lt)
    if noise is None:
        u = th.rand(batch, m, dtype=lt.dtype, device=lt.device)
        eps = th.randn(batch, m, dtype=lt.dtype, device=lt.device)
    else:
        u, eps = (t.reshape(batch, m) for t in noise)
    l_top = lt.amax(dim=0, keepdim=True)
    cdf = (lt - l_top).exp_().cumsum_(dim=0)
    total = cdf[-1:]
    # the first index whose cdf reaches u * total (searchsorted's left side); the clamp guards round-off
    k = (cdf < u.t().mul(total)).sum(dim=0, keepdim=True).clamp_max_(n - 1)
    x = (eps.t().unsqueeze(0) * lsd.exp().expand(lt.shape).gather(0, k)).add_(mu.expand(lt.shape).gather(0, k))
    z = (x - mu).mul_((-lsd).exp())
    _, lse_joint = particle_scores(lt, lsd, z, dim=0, responsibilities=False)
    log_p = lse_joint.sub_(total.log().add_(l_top)).sub_(tanh_log_det_jacobian(x))
    return x.tanh().squeeze(0).t(), log_p.sum(dim=1).view(-1) - m * _HALF_LOG_2PI


def squashed_sample_log_prob_nograd(
    logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, noise: tuple[th.Tensor, th.Tensor] | None = None
) -> tuple[th.Tensor, th.Tensor]:
    """A squashed draw and its exact log-density without gradients (SAC's critic target), in one pass.

    The particle index is an inverse-CDF draw (one uniform per dimension, as a large
    ``ParticleMixture.sample``), then one normal per dimension for the chosen particle; the
    weights' normaliser is the CDF's last entry, so ``softmax`` is never formed.

    :param logits: ``(*batch, m, n)``
    :param loc: pre-tanh particle means, ``(m, n)``
    :param log_scale: particle log-stds, ``(m, n)``
    :param noise: ``(u, eps)`` to use instead of fresh draws, ``(*batch, m)`` each (drawn in that order)
    :return: actions in ``(-1, 1)``, ``(*batch, m)``, and their log-densities, ``(*batch,)``
    """
    batch, m = logits.shape[:-2], logits.shape[-2]
    action, log_prob = squashed_sample_log_prob_nograd_pm(particle_major(logits.detach()), loc, log_scale, noise)
    return action.reshape(*batch, m), log_prob.view(batch)
