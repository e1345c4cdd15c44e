"""The TD3 straight-through action and the no-gradient mode as one C++ loop per state and dimension
(``torch.utils.cpp_extension.load_inline``, -O3; needs a C++ compiler and ``pip install ninja``),
checked against the package's passes, then timed hot and with the caches flushed."""

import os
import time

import torch as th
from torch.utils.cpp_extension import load_inline

from sb3_pfpn.common import fused

SOURCE = r"""
#include <torch/extension.h>
#include <cmath>
std::vector<torch::Tensor> st_forward(torch::Tensor logits, torch::Tensor f) {
  const int64_t n = logits.size(-1), m = f.size(0), R = logits.numel() / n;
  auto action = torch::empty({R}, logits.options());
  auto k = torch::empty({R}, logits.options().dtype(torch::kLong));
  const float* L = logits.data_ptr<float>(); const float* F = f.data_ptr<float>();
  float* A = action.data_ptr<float>(); int64_t* K = k.data_ptr<int64_t>();
  for (int64_t r = 0; r < R; ++r) {
    const float* l = L + r * n; int64_t best = 0; float top = l[0];
    for (int64_t j = 1; j < n; ++j) if (l[j] > top) { top = l[j]; best = j; }
    K[r] = best; A[r] = F[(r % m) * n + best];
  }
  return {action, k};
}
std::vector<torch::Tensor> st_backward(torch::Tensor grad, torch::Tensor logits, torch::Tensor f,
                                       torch::Tensor k, torch::Tensor action) {
  const int64_t n = logits.size(-1), m = f.size(0), R = logits.numel() / n;
  auto out = torch::empty_like(logits); auto gloc = torch::zeros_like(f);
  const float* L = logits.data_ptr<float>(); const float* F = f.data_ptr<float>();
  const float* G = grad.data_ptr<float>(); const int64_t* K = k.data_ptr<int64_t>();
  const float* A = action.data_ptr<float>(); float* O = out.data_ptr<float>(); float* GL = gloc.data_ptr<float>();
  std::vector<float> e(n);
  for (int64_t r = 0; r < R; ++r) {
    const float* l = L + r * n; const float* fi = F + (r % m) * n; float* o = O + r * n;
    float top = l[0]; for (int64_t j = 1; j < n; ++j) top = l[j] > top ? l[j] : top;
    float S = 0.f, T = 0.f;
    for (int64_t j = 0; j < n; ++j) { e[j] = std::exp(l[j] - top); S += e[j]; T += e[j] * fi[j]; }
    const float inv = 1.f / S, fbar = T * inv, a = G[r] * inv;
    for (int64_t j = 0; j < n; ++j) o[j] = a * e[j] * (fi[j] - fbar);
    GL[(r % m) * n + K[r]] += G[r] * (1.f - A[r] * A[r]);
  }
  return {out, gloc};
}
"""
ext = load_inline("sb3_pfpn_st_check", cpp_sources=SOURCE, functions=["st_forward", "st_backward"], extra_cflags=["-O3"])


class Kernel(th.autograd.Function):
    @staticmethod
    def forward(ctx, logits, loc):
        lc, f = logits.contiguous(), th.tanh(loc.detach()).contiguous()
        action, k = ext.st_forward(lc, f)
        ctx.save_for_backward(lc, f, k, action)
        ctx.shape = logits.shape
        return action.view(logits.shape[:-1])

    @staticmethod
    def backward(ctx, grad):
        lc, f, k, action = ctx.saved_tensors
        grad_logits, grad_loc = ext.st_backward(grad.contiguous(), lc, f, k, action)
        return grad_logits.view(ctx.shape), grad_loc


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
outs = []
for fn in (lambda: fused.straight_through_mode(logits, loc, True), lambda: Kernel.apply(logits, loc)):
    logits.grad = loc.grad = None
    action = fn()
    action.backward(g)
    outs.append((action.detach(), logits.grad.clone(), loc.grad.clone()))
print("max |difference| (action, d logits, d loc):", [float((a - b).abs().max()) for a, b in zip(*outs, strict=True)])
for name, fn in (
    ("package", lambda: fused.straight_through_mode(logits, loc, True)),
    ("kernel", lambda: Kernel.apply(logits, loc)),
):
    step = lambda fn=fn: fn().backward(g)  # noqa: E731
    print(f"{name}: forward + backward {bench(step, False):.1f} µs hot, {bench(step, True):.1f} flushed")
with th.no_grad():
    mode = lambda: ext.st_forward(logits.contiguous(), th.tanh(loc).contiguous())  # noqa: E731
    print(
        f"no-gradient mode: package {bench(lambda: fused.squashed_mode(logits, loc), False):.1f} µs, "
        f"kernel {bench(mode, False):.1f} µs"
    )
