"""The env's own step() replaying 3000 recorded actions of either trained PPO policy, with and without torch.set_flush_denormal (µs, medians of 5 alternated replays).

A record of how the numbers on the results page were taken, run as it was (2026-12-17), not a maintained tool.
"""
import time, os, statistics as st
import torch as th, numpy as np
from sb3_pfpn.throughput import build_model, make_configs, make_env
th.set_num_threads(1)
acts = {}
for c in make_configs([10]):
    model, env = build_model("ppo", "HalfCheetahBulletEnv-v0", c, 0)
    model.learn(2048 * 5)
    # record a rollout's actions as PPO would send them (clipped), stochastic
    e = make_env("HalfCheetahBulletEnv-v0"); obs, _ = e.reset(seed=1)
    seq = []
    for i in range(3000):
        a, _ = model.predict(obs, deterministic=False)
        a = np.clip(a, -1, 1)
        seq.append(a)
        obs, r, term, trunc, _ = e.step(a)
        if term or trunc: obs, _ = e.reset()
    acts[c.name] = np.array(seq)
    print(c.name, "frac |a|==1:", float((np.abs(acts[c.name]) >= 1).mean()), "mean |a|", float(np.abs(acts[c.name]).mean()))
def replay(seq, flush):
    e = make_env("HalfCheetahBulletEnv-v0"); e.reset(seed=1)
    th.set_flush_denormal(flush)
    t = 0.0
    for a in seq:
        t0 = time.perf_counter(); _, _, term, trunc, _ = e.step(a); t += time.perf_counter() - t0
        if term or trunc: e.reset()
    th.set_flush_denormal(False)
    e.close()
    return t / len(seq) * 1e6
res = {(k, f): [] for k in acts for f in (0, 1)}
for r in range(5):
    for k in acts:
        for f in (0, 1) if r % 2 else (1, 0):
            res[(k, f)].append(replay(acts[k], bool(f)))
for key, v in res.items(): print(key, "env.step us median", round(st.median(v), 1), [round(x) for x in v])
