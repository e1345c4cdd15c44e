"""Adam's update ops on each actor/critic parameter's real moments after 1500 TD3 steps, with and without
``torch.set_flush_denormal`` (µs per op; only parameters where flushing changes a time by > 2 µs)."""

import os
import time

import torch as th

import sb3_pfpn.common.particle_head as particle_head
from sb3_pfpn.throughput import build_model, make_configs

particle_head.MOMENT_FLOOR = 0  # the moments as Adam leaves them


def bench(fn, k=1000):
    for _ in range(30):
        fn()
    start = time.perf_counter()
    for _ in range(k):
        fn()
    return (time.perf_counter() - start) / k * 1e6


th.set_num_threads(1)
print("load average", os.getloadavg())
for config in make_configs([10]):
    model, _ = build_model("td3", "HalfCheetahBulletEnv-v0", config, 0)
    model.learn(1500)
    for label, opt, module in (
        ("actor", model.actor.optimizer, model.actor),
        ("critic", model.critic.optimizer, model.critic),
    ):
        for name, p in module.named_parameters():
            state = opt.state.get(p)
            if not state:
                continue
            exp_avg, exp_avg_sq = state["exp_avg"], state["exp_avg_sq"]
            denom, grad, param = (
                exp_avg_sq.sqrt().add_(1e-8),
                th.zeros_like(p) if p.grad is None else p.grad,
                p.detach().clone(),
            )
            times = []
            for flush in (False, True):
                th.set_flush_denormal(flush)
                update = lambda p=param, m=exp_avg, d=denom: p.clone().addcdiv_(m, d, value=-3e-4)  # noqa: E731
                decay = lambda m=exp_avg, g=grad: m.clone().lerp_(g, 0.1)  # noqa: E731
                times.append((bench(update), bench(decay)))
            th.set_flush_denormal(False)
            (a0, l0), (a1, l1) = times
            if a0 - a1 > 2 or l0 - l1 > 2:
                print(
                    f"{config.name} {label} {name} {tuple(p.shape)}: "
                    f"addcdiv_ {a0:.1f} / {a1:.1f} flushed, lerp_ {l0:.1f} / {l1:.1f}"
                )
