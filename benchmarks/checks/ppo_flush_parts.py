"""The PPO acting forward at one state (µs per call) and whole train() calls (ms) of both policies after 8192 steps, with and without torch.set_flush_denormal, medians of 8 alternated rounds.

A record of how the numbers on the results page were taken, run as it was (2026-12-17), not a maintained tool.
"""
import time, os, statistics as st
import torch as th, numpy as np
from sb3_pfpn.throughput import build_model, make_configs
th.set_num_threads(1)
print("load", os.getloadavg())
models = {}
for c in make_configs([10]):
    model, env = build_model("ppo", "HalfCheetahBulletEnv-v0", c, 0)
    model.learn(2048 * 4)
    models[c.name] = model
obs = th.as_tensor(np.random.randn(1, 26).astype(np.float32))
def collect_rollouts(self, n=300):
    t0 = time.perf_counter()
    with th.no_grad():
        for _ in range(n):
            a, v, lp = self.policy(obs)
    return (time.perf_counter() - t0) / n * 1e6
def train(self):
    t0 = time.perf_counter(); self.train(); return (time.perf_counter() - t0) * 1e3
res = {(p, k, f): [] for p in ("act", "train") for k in models for f in (0, 1)}
for r in range(8):
    for k, m in models.items():
        for f in ((0, 1) if r % 2 else (1, 0)):
            th.set_flush_denormal(bool(f))
            m.policy.set_training_mode(False)
            res[("act", k, f)].append(collect_rollouts(m))
            res[("train", k, f)].append(train(m))
            th.set_flush_denormal(False)
for key, v in res.items(): print(key, round(st.median(v), 1))
print("load", os.getloadavg())
