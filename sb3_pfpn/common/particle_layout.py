"""Where the particles start, and the logits layer's initialisation, temperature floor and ordinal map.

Pure functions of shapes and bounds, used by the particle head and the policies that build it.
"""

from __future__ import annotations

import numpy as np
import torch as th
from torch import nn
from torch.nn import functional as F

__all__ = ["bound_logits", "even_particles", "init_logits_layer", "ordinal_logits", "shape_logits", "squashed_particles"]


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


def bound_logits(logits: th.Tensor, bound: float) -> th.Tensor:
    """The weights' temperature floor ``b * tanh(l / b)`` (``logits_bound``), elementwise: any layout.

    :param logits: raw logits, any shape
    :param bound: ``b > 0``
    :return: logits in ``(-b, b)``, same shape
    """
    return th.tanh(logits / bound) * bound  # not in place: tanh's backward reads its output


def ordinal_logits(logits: th.Tensor, dim: int = -1) -> th.Tensor:
    """Tang & Agrawal's ordinal logits (``ordinal=True``) along the particle (or bin) axis ``dim``.

    With ``s_k = sigmoid(l_k)``, the logit of the ``j``-th atom is
    ``sum_{k <= j} log s_k + sum_{k > j} log(1 - s_k)``: one raw logit moves the weights of all the
    atoms on one side of it together, so the weights inherit the atoms' order (neighbours share
    mass; a shift of the raw logits shifts the distribution's bulk instead of reweighting atoms
    one by one). All-zero raw logits give uniform weights, as with the plain softmax.

    :param logits: raw logits, the atoms along ``dim`` in their order (any layout)
    :param dim: the atom axis (``-1`` for ``(B, m, n)``, ``0`` for the fused ``(n, m, B)``)
    :return: ordinal logits, same shape
    """
    below = F.logsigmoid(logits).cumsum(dim)  # sum_{k <= j} log s_k
    above = F.logsigmoid(-logits)
    return below + (above.sum(dim, keepdim=True) - above.cumsum(dim))  # + sum_{k > j} log(1 - s_k)


def shape_logits(logits: th.Tensor, bound: float | None, ordinal: bool, dim: int = -1) -> th.Tensor:
    """The head's logits rules in their order: the temperature floor on the raw logits, then the ordinal map.

    :param logits: raw logits, any layout with the atoms along ``dim``
    :param bound: ``logits_bound`` (``None``: none)
    :param ordinal: apply :func:`ordinal_logits`
    :param dim: the atom axis
    :return: the logits the softmax sees, same shape
    """
    if bound is not None:
        logits = bound_logits(logits, bound)
    return ordinal_logits(logits, dim) if ordinal else logits


def init_logits_layer(layer: nn.Linear, gain: float) -> None:
    """Orthogonal weights with ``gain`` and a zero bias (SB3's ``init_weights`` rule).

    :param layer: the logits layer
    :param gain: orthogonal gain (SB3 action heads: 0.01; the PFPN reference: 1.0)
    """
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
