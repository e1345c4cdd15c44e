"""The mixture's intermediates on a real PPO minibatch after 10,240 steps (subnormal counts), then evaluate_actions forward + backward of both policies with and without torch.set_flush_denormal (µs, medians of 10 alternated rounds).

A record of how the numbers on the results page were taken, run as it was (2026-12-17), not a maintained tool.
"""
import time, os, statistics as st
import torch as th, numpy as np
from sb3_pfpn.throughput import build_model, make_configs
from sb3_pfpn.common.fused import _softmax_parts
th.set_num_threads(1)
tiny = th.finfo(th.float32).tiny
def sub(t): return int(((t != 0) & (t.abs() < tiny)).sum()), t.numel()
models = {}
for c in make_configs([10]):
    model, env = build_model("ppo", "HalfCheetahBulletEnv-v0", c, 0)
    model.learn(2048 * 5)
    models[c.name] = model
m = models["pfpn10"]; pol = m.policy; head = pol.action_net
buf = m.rollout_buffer
data = next(buf.get(128))
obs, act = data.observations, data.actions
with th.no_grad():
    lat = pol.mlp_extractor.forward_actor(pol.extract_features(obs))
    logits = head(lat)
    loc, ls = head.loc, head.log_std
    w, lse = _softmax_parts(logits)
    log_w = logits - lse
    z = (act.unsqueeze(-1) - loc) * (-ls).exp()
    joint = th.addcmul(logits - ls, z, z, value=-0.5)
    r, lj = _softmax_parts(joint)
    print("w", sub(w), "r", sub(r), "w*log_w", sub(w * log_w), "min logit gap", float((logits - logits.amax(-1, keepdim=True)).min()))
    print("joint-shift min", float((joint - joint.amax(-1, keepdim=True)).min()), "frac < -87.3", float(((joint - joint.amax(-1, keepdim=True)) < -87.3).float().mean()), "frac in (-103.3,-87.3)", float((((joint - joint.amax(-1, keepdim=True)) < -87.3) & ((joint - joint.amax(-1, keepdim=True)) > -103.3)).float().mean()))
    print("std range", float(ls.exp().min()), float(ls.exp().max()))
# time evaluate_actions fwd+bwd per model with flush off/on
def fb(model):
    p = model.policy
    def f():
        v, lp, ent = p.evaluate_actions(obs, act)
        (lp.mean() + ent.mean() + v.mean()).backward()
        p.optimizer.zero_grad(set_to_none=True)
    return f
def t(f, k=50):
    t0 = time.perf_counter()
    for _ in range(k): f()
    return (time.perf_counter() - t0) / k * 1e6
res = {(k, fl): [] for k in models for fl in (0, 1)}
for rr in range(10):
    for k, mm in models.items():
        for fl in ((0, 1) if rr % 2 else (1, 0)):
            th.set_flush_denormal(bool(fl)); res[(k, fl)].append(t(fb(mm))); th.set_flush_denormal(False)
for key, v in res.items(): print(key, "evaluate_actions fwd+bwd us", round(st.median(v)))
