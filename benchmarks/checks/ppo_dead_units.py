"""Dead ReLU units and Adam's subnormal work in the PPO throughput benchmark, Gaussian vs PFPN, per seed.

For each seed (the benchmark's round ``r`` uses seed ``r``) both models learn the benchmark's
2048 warm-up + 8192 timed steps (:mod:`sb3_pfpn.throughput` PPO settings). Then, per hidden
layer: how many weight entries got an exactly zero gradient in the last minibatch (a unit dead
in every state of it) and how many Adam first moments are below 1e-30 (on their way through the
subnormal range, where x86 arithmetic is slow). Last, one full ``optimizer.step()`` of each model
on a copy of its real moments and gradients, timed with and without ``torch.set_flush_denormal``
(µs, median of 31 blocks of 20 steps from the saved state, alternated); the difference is what subnormal floats cost
the step. Read by eye; prints the load average.
"""

import copy
import os
import statistics
import time

import torch as th

from sb3_pfpn.throughput import build_model, make_configs

th.set_num_threads(1)
print("load average", os.getloadavg())


def step_copy(policy: th.nn.Module, optimizer: th.optim.Optimizer) -> tuple[th.optim.Optimizer, dict, list]:
    """An Adam over copies of ``policy``'s parameters, gradients and moments, and what restores them."""
    params = [p.detach().clone().requires_grad_(True) for p in policy.parameters()]
    for q, p in zip(params, policy.parameters(), strict=True):
        q.grad = p.grad.detach().clone()
    copied = type(optimizer)(params, **{k: v for k, v in optimizer.defaults.items() if k != "params"})
    state = copy.deepcopy(optimizer.state_dict())
    return copied, state, [p.detach().clone() for p in params]


def time_steps(stepper: tuple[th.optim.Optimizer, dict, list], flush: bool, calls: int = 20) -> float:
    """µs per ``step()`` from the saved moments and parameters (restored first, untimed)."""
    optimizer, state, values = stepper
    optimizer.load_state_dict(copy.deepcopy(state))
    with th.no_grad():
        for p, v in zip(optimizer.param_groups[0]["params"], values, strict=True):
            p.copy_(v)
    th.set_flush_denormal(flush)
    start = time.perf_counter()
    for _ in range(calls):
        optimizer.step()
    th.set_flush_denormal(False)
    return (time.perf_counter() - start) / calls * 1e6


for seed in range(5):
    steppers = {}
    for config in make_configs([10]):
        model, _ = build_model("ppo", "HalfCheetahBulletEnv-v0", config, seed)
        model.learn(2048 + 8192)
        policy, opt = model.policy, model.policy.optimizer
        counts = []
        for name, p in policy.named_parameters():
            if p.dim() == 2 and "mlp_extractor" in name:
                tiny = int(((opt.state[p]["exp_avg"] != 0) & (opt.state[p]["exp_avg"].abs() < 1e-30)).sum())
                layer = ".".join(name.split(".")[1:3])
                counts.append(f"{layer}: zero grad {int((p.grad == 0).sum())}, |m| < 1e-30 {tiny}")
        print(f"seed {seed} {config.name}: " + "; ".join(counts))
        steppers[config.name] = step_copy(policy, opt)
    times: dict[tuple[str, bool], list[float]] = {(name, f): [] for name in steppers for f in (False, True)}
    for block in range(31):
        for name, copied in steppers.items():
            for flush in (False, True) if block % 2 else (True, False):
                times[(name, flush)].append(time_steps(copied, flush))
    med = {key: statistics.median(v) for key, v in times.items()}
    print(
        f"seed {seed} optimizer.step µs: "
        + ", ".join(f"{name} {med[(name, False)]:.0f} ({med[(name, True)]:.0f} flushed)" for name in steppers)
    )
print("load average", os.getloadavg())
