"""The TD3 actor's parts timed per call inside ``train()`` (10 rounds of 50 alternated calls per model)."""

import collections
import functools
import os
import time

import torch as th

import sb3_pfpn.common.fused as fused
from sb3_pfpn.throughput import build_model, make_configs

seconds: dict[str, float] = collections.defaultdict(float)
calls: dict[str, int] = collections.defaultdict(int)


def wrap(obj, attr, name):
    fn = getattr(obj, attr)

    @functools.wraps(fn)
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[name] += time.perf_counter() - start
            calls[name] += 1

    setattr(obj, attr, timed)


th.set_num_threads(1)
print("load average", os.getloadavg())
models = {}
for config in make_configs([10]):
    model, _ = build_model("td3", "HalfCheetahBulletEnv-v0", config, 0)
    model.learn(1500)
    models[config.name] = model
    wrap(model.actor, "forward", config.name + ".actor_forward")
    if config.name == "gaussian":
        wrap(model.actor.mu, "forward", "gaussian.mlp")
    else:
        wrap(model.actor.latent_pi, "forward", config.name + ".latent_mlp")
        wrap(model.actor.head, "forward", config.name + ".logits_layer")
wrap(fused, "straight_through_mode", "straight_through_action")
for r in range(10):
    for name in list(models) if r % 2 == 0 else list(models)[::-1]:
        for _ in range(50):
            models[name].policy.set_training_mode(True)
            models[name].train(1, 256)
for name in sorted(seconds):
    print(f"{name:34s} {seconds[name] / calls[name] * 1e6:8.1f} µs/call ({calls[name]} calls)")
