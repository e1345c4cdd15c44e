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

- ``log p(x) = logsumexp_k(logits_k - log sigma_k - z_k^2 / 2) - logsumexp_k(logits_k) - log(2 pi) / 2``;
  ``d/d logits_k = r_k - w_k``, ``d/d mu_k = r_k z_k / sigma_k``, ``d/d log sigma_k = r_k (z_k^2 - 1)``,
  ``d/dx = -sum_k r_k z_k / sigma_k``.
- ``H(w) = -sum_k w_k log w_k``; ``d/d logits_k = -w_k (log w_k + H)``.
- Straight-through draw with soft weights ``y = softmax((logits + g) / T)`` and values ``f_k``:
  ``d/d logits_k (sum_k y_k f_k) = y_k (f_k - sum_j y_j f_j) / T``.

All functions are once differentiable (no higher-order gradients; none of the algorithms needs them).
"""

from __future__ import annotations

import math
from typing import Any

import torch as th
from torch.autograd.function import FunctionCtx, once_differentiable

__all__ = ["mixture_log_prob", "straight_through_mode", "straight_through_sample", "weight_entropy"]

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def _softmax_parts(x: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """``softmax(x)`` over the last axis and ``logsumexp(x)`` with a kept last axis, from one ``exp``."""
    shift = x.amax(dim=-1, keepdim=True)
    e = (x - shift).exp()
    total = e.sum(dim=-1, keepdim=True)
    return e / total, total.log() + shift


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
        slots = (index.squeeze(-1) + th.arange(m, device=index.device) * n).reshape(-1)  # flat (i, k) per sample
        out = th.zeros(m * n, dtype=values.dtype, device=values.device)
        return out.index_add_(0, slots, values.reshape(-1)).view(m, n)
    hit = th.zeros(shape, dtype=values.dtype, device=values.device).scatter_(-1, index, values.unsqueeze(-1))
    return _reduce_to(hit, like)


class _MixtureLogProb(th.autograd.Function):
    @staticmethod
    def forward(ctx: Any, logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, x: th.Tensor) -> th.Tensor:
        w, lse = _softmax_parts(logits)
        z = (x.unsqueeze(-1) - loc) * (-log_scale).exp()
        r, lse_joint = _softmax_parts(th.addcmul(logits - log_scale, z, z, value=-0.5))
        ctx.save_for_backward(w, r, z, log_scale, loc)
        ctx.shapes = (logits.shape, x.shape)
        return (lse_joint - lse).squeeze(-1) - _HALF_LOG_2PI

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor | None, ...]:
        w, r, z, log_scale, loc = ctx.saved_tensors
        g = grad.unsqueeze(-1)
        gr = g * r
        logits_shape, x_shape = ctx.shapes
        # every gradient is summed over the dimensions its input was broadcast along
        grad_logits = (gr - g * w).sum_to_size(logits_shape) if ctx.needs_input_grad[0] else None
        grz = gr * z * (-log_scale).exp()  # d/d mu_k = r_k z_k / sigma_k
        grad_loc = _reduce_to(grz, loc) if ctx.needs_input_grad[1] else None
        grad_log_scale = _reduce_to(th.addcmul(-gr, gr * z, z), log_scale) if ctx.needs_input_grad[2] else None
        grad_x = (-grz.sum(dim=-1)).sum_to_size(x_shape) if ctx.needs_input_grad[3] else None
        return grad_logits, grad_loc, grad_log_scale, grad_x


def mixture_log_prob(logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, x: th.Tensor) -> th.Tensor:
    """Per-dimension log-density of the (unsquashed) mixture at ``x``.

    :param logits: unnormalised log-weights, ``(*batch, m, n)``
    :param loc: particle means, broadcastable to ``logits``
    :param log_scale: particle log-stds, broadcastable to ``logits``
    :param x: points, ``(*batch, m)``
    :return: ``logsumexp_k(log w_k + log N(x; mu_k, sigma_k))``, ``(*batch, m)``
    """
    return _MixtureLogProb.apply(logits, loc, log_scale, x)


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
    @staticmethod
    def forward(ctx: Any, logits: th.Tensor, loc: th.Tensor, squash: bool) -> th.Tensor:
        w, _ = _softmax_parts(logits)
        f = th.tanh(loc) if squash else loc
        f = f.expand(logits.shape)
        k = logits.argmax(dim=-1, keepdim=True)
        action = f.gather(-1, k).squeeze(-1)
        centred = f - (w * f).sum(dim=-1, keepdim=True)
        ctx.save_for_backward(w, centred, k, action, loc)
        ctx.squash, ctx.shape = squash, logits.shape
        return action

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor | None, ...]:
        w, centred, k, action, loc = ctx.saved_tensors
        grad_logits = grad.unsqueeze(-1) * w * centred if ctx.needs_input_grad[0] else None
        grad_loc = None
        if ctx.needs_input_grad[1]:
            particle = grad * (1.0 - action * action) if ctx.squash else grad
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
