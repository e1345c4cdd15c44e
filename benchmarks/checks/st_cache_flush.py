"""The TD3 straight-through action (forward + backward, 256 x 6 x 10) hot and with the caches flushed
(a 4 MB buffer written before each call), against a variant with two fewer full-size passes."""

import os
import time
from typing import Any

import torch as th
from torch.autograd.function import once_differentiable

from sb3_pfpn.common import fused


class FewerPasses(th.autograd.Function):
    """No normalised weights and no stored centred values; the same values and gradients."""

    @staticmethod
    def forward(ctx: Any, logits, loc, squash):
        top, k = logits.max(dim=-1, keepdim=True)
        e = logits.sub(top).exp_()
        inv = e.sum(dim=-1, keepdim=True).reciprocal_()
        f = th.tanh(loc) if squash else loc
        fbar = (e * f).sum(dim=-1, keepdim=True).mul_(inv)
        action = f.expand(logits.shape).gather(-1, k).squeeze(-1)
        ctx.save_for_backward(e, inv, fbar, f, k, action, loc)
        ctx.squash, ctx.shape = squash, logits.shape
        return action

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad):
        e, inv, fbar, f, k, action, loc = ctx.saved_tensors
        grad_logits = (f - fbar).mul_(e).mul_(grad.unsqueeze(-1) * inv)
        particle = grad * (1.0 - action * action) if ctx.squash else grad
        return grad_logits, fused._scatter_to(particle, k, ctx.shape, loc), None


def bench(fn, pollute, k=1000):
    for _ in range(30):
        fn()
    total = 0.0
    for _ in range(k):
        if pollute:
            junk.add_(1.0)
        start = time.perf_counter()
        fn()
        total += time.perf_counter() - start
    return total / k * 1e6


th.set_num_threads(1)
print("load average", os.getloadavg())
logits = (th.randn(256, 6, 10) * 2).requires_grad_()
loc, g, junk = th.randn(6, 10, requires_grad=True), th.randn(256, 6), th.randn(1 << 20)
for name, fn in (("package", fused.straight_through_mode), ("fewer passes", FewerPasses.apply)):
    step = lambda fn=fn: fn(logits, loc, True).backward(g)  # noqa: E731
    print(f"{name}: {bench(step, False):.1f} µs hot, {bench(step, True):.1f} µs with the caches flushed")
