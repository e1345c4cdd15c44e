"""The PFPN PPO acting forward at one state under torch.inference_mode (the package) against plain no_grad, SB3's Gaussian alongside (µs, medians of 40 alternated blocks).

A record of how the numbers on the results page were taken, run as it was (2026-12-17), not a maintained tool.
"""
import time, os, statistics as st, contextlib
import torch as th, numpy as np
import sb3_pfpn.common.policies as pol_mod
from sb3_pfpn.throughput import build_model, make_configs
th.set_num_threads(1)
print("load", os.getloadavg())
models = {}
for c in make_configs([10]):
    model, env = build_model("ppo", "HalfCheetahBulletEnv-v0", c, 0)
    model.learn(2048)
    model.policy.set_training_mode(False)
    models[c.name] = model
obs = th.as_tensor(np.random.randn(1, 26).astype(np.float32))
real_inf = th.inference_mode
class Null:
    def __init__(self, *a): pass
    def __enter__(self): return self
    def __exit__(self, *a): return False
def collect_rollouts(self, n=300):
    pol = self.policy
    t0 = time.perf_counter_ns()
    with th.no_grad():
        for _ in range(n):
            a, v, lp = pol(obs)
            a.cpu().numpy(); v.cpu().numpy(); lp.cpu().numpy()
    return (time.perf_counter_ns() - t0) / n / 1e3
variants = {"gaussian": ("gaussian", real_inf), "pfpn_inf": ("pfpn10", real_inf), "pfpn_nograd": ("pfpn10", Null)}
res = {k: [] for k in variants}
for r in range(40):
    items = list(variants.items()) if r % 2 else list(reversed(variants.items()))
    for k, (name, ctx) in items:
        pol_mod.th.inference_mode = ctx
        res[k].append(collect_rollouts(models[name]))
        pol_mod.th.inference_mode = real_inf
for k, v in res.items(): print(f"{k:12s} median {st.median(v):6.1f} min {min(v):6.1f}")
print("load", os.getloadavg())
