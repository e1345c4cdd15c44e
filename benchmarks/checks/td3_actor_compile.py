"""The TD3 actor's forward and backward at 256 states: SB3's Gaussian, the package's PFPN actor, and both
under ``torch.compile`` (inductor, CPU).

Real TD3 actors for HalfCheetahBulletEnv-v0 (m = 6, n = 10, ``net_arch=[256, 256]``): what the actor
loss costs before the critic, ``actor(obs).backward(g)`` with a fixed ``g``. The compiled variants are
compiled once before timing (the seconds it takes are printed). Medians of alternated rounds, µs per
call. ``.venv/bin/python benchmarks/checks/td3_actor_compile.py``.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import pybullet_envs_gymnasium  # noqa: F401
import torch as th
from stable_baselines3 import TD3

import sb3_pfpn  # noqa: F401


def per_call(fn: Callable[[], object], calls: int = 300) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def main(rounds: int = 9, batch: int = 256) -> None:
    th.set_num_threads(1)
    print(f"torch {th.__version__}; 1-min load average {os.getloadavg()[0]:.2f}")
    env = gym.make("HalfCheetahBulletEnv-v0")
    actors = {}
    for name, policy, kwargs in [("gaussian", "MlpPolicy", {}), ("pfpn10", "PFPNMlpPolicy", {"n_particles": 10})]:
        actors[name] = TD3(policy, env, policy_kwargs={"net_arch": [256, 256], **kwargs}, seed=0).actor
    obs = th.randn(batch, env.observation_space.shape[0])
    grad = th.randn(batch, env.action_space.shape[0])
    calls: dict[str, Callable[[], object]] = {}
    for name, actor in actors.items():
        calls[name] = lambda actor=actor: actor(obs).backward(grad)
        compiled = th.compile(actor)
        start = time.perf_counter()
        compiled(obs).backward(grad)
        print(f"{name}: torch.compile took {time.perf_counter() - start:.1f} s")
        calls[f"{name} compiled"] = lambda compiled=compiled: compiled(obs).backward(grad)
    for fn in calls.values():
        per_call(fn, 50)
    times: dict[str, list[float]] = {name: [] for name in calls}
    for rnd in range(rounds):
        order = list(calls) if rnd % 2 == 0 else list(reversed(calls))
        for name in order:
            times[name].append(per_call(calls[name]))
    print(f"median µs per forward + backward over {rounds} alternated rounds (1-min load {os.getloadavg()[0]:.2f}):")
    for name, values in times.items():
        print(f"  {name:>18}: {statistics.median(values):7.1f}  (range {min(values):.1f}-{max(values):.1f})")


if __name__ == "__main__":
    main()
