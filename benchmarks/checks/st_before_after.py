"""The TD3 straight-through action (forward + backward, 256 x 6 x 10, hot) of the package against the
formulation it had before commit 5e839c8 (normalised weights and stored centred values, five
full-size tensors), alternated over 9 rounds of 1000 calls each; prints the medians."""

import os
import statistics
import time
from typing import Any

import torch as th
from torch.autograd.function import once_differentiable

from sb3_pfpn.common import fused


class Before(th.autograd.Function):
    """``fused._StraightThroughMode`` as it was before 5e839c8; the same values and gradients."""

    @staticmethod
    def forward(ctx: Any, logits, loc, squash):
        top, k = logits.max(dim=-1, keepdim=True)
        w = (logits - top).exp_()
        w = w.div_(w.sum(dim=-1, keepdim=True))
        f = (th.tanh(loc) if squash else loc).expand(logits.shape)
        action = f.gather(-1, k).squeeze(-1)
        centred = f - (w * f).sum(dim=-1, keepdim=True)
        ctx.save_for_backward(w, centred, k, action, loc)
        ctx.squash, ctx.shape = squash, logits.shape
        return action

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad):
        w, centred, k, action, loc = ctx.saved_tensors
        grad_logits = grad.unsqueeze(-1) * w * centred
        particle = grad * (1.0 - action * action) if ctx.squash else grad
        return grad_logits, fused._scatter_to(particle, k, ctx.shape, loc), None


th.set_num_threads(1)
print("load average before", os.getloadavg())
logits = (th.randn(256, 6, 10) * 2).requires_grad_()
loc, g = th.randn(6, 10, requires_grad=True), th.randn(256, 6)
steps = {"package": fused.straight_through_mode, "before 5e839c8": Before.apply}
outputs = [(a, *th.autograd.grad(a, (logits, loc), g)) for a in (fn(logits, loc, True) for fn in steps.values())]
for x, y in zip(*outputs, strict=True):  # the same values and gradients
    th.testing.assert_close(x, y)
times: dict[str, list[float]] = {name: [] for name in steps}
for _ in range(9):
    for name, fn in steps.items():
        for _ in range(100):
            fn(logits, loc, True).backward(g)
        start = time.perf_counter()
        for _ in range(1000):
            fn(logits, loc, True).backward(g)
        times[name].append((time.perf_counter() - start) / 1000 * 1e6)
for name, ts in times.items():
    print(f"{name}: {statistics.median(ts):.1f} µs (rounds {min(ts):.0f}-{max(ts):.0f})")
print("load average after", os.getloadavg())
