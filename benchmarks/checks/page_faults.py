"""Minor page faults per TD3 ``learn()`` step and per ``train()`` call, Gaussian vs PFPN (HalfCheetahBulletEnv-v0)."""

import os
import resource
import time

import torch as th

from sb3_pfpn.throughput import build_model, make_configs


def faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


th.set_num_threads(1)
print("load average", os.getloadavg())
models = {}
for config in make_configs([10]):
    model, _ = build_model("td3", "HalfCheetahBulletEnv-v0", config, 0)
    model.learn(1500)
    models[config.name] = model
for _ in range(3):
    for name, model in models.items():
        f0, t0 = faults(), time.perf_counter()
        model.learn(300, reset_num_timesteps=False)
        print(f"{name}: learn() {(faults() - f0) / 300:.1f} faults/step, {(time.perf_counter() - t0) / 300 * 1e6:.0f} µs/step")
        f0 = faults()
        for _ in range(100):
            model.train(1, 256)
        print(f"{name}: train() alone {(faults() - f0) / 100:.2f} faults/call")
