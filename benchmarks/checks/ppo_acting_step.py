"""The PPO acting step's distribution part alone: PFPN as the package does it, the same tensor work
written out with no Python around it, and SB3's Gaussian.

One HalfCheetahBulletEnv-v0 state (m = 6, n = 10), under ``torch.inference_mode()`` as during
collection, with the head's acted-state tracking on: what ``forward`` does after the MLP, i.e.
``_get_action_dist_from_latent`` then ``get_actions()`` then ``log_prob`` of the draw. Medians of
alternated rounds, µs per call. Runs on any commit (the written-out variant needs no package code):
``PYTHONPATH=<worktree> .venv/bin/python benchmarks/checks/ppo_acting_step.py``.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import pybullet_envs_gymnasium  # noqa: F401
import torch as th
import torch.nn.functional as F
from stable_baselines3 import PPO

import sb3_pfpn

HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


def per_call(fn: Callable[[], object], calls: int = 2000) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def main(rounds: int = 15) -> None:
    th.set_num_threads(1)
    print(f"sb3_pfpn from {os.path.dirname(sb3_pfpn.__file__)}; 1-min load average {os.getloadavg()[0]:.2f}")
    env = gym.make("HalfCheetahBulletEnv-v0")
    gauss = PPO("MlpPolicy", env, seed=0).policy
    pfpn = PPO("PFPNMlpPolicy", env, policy_kwargs=dict(n_particles=10), seed=0).policy
    for policy in (gauss, pfpn):
        policy.set_training_mode(False)
    head = pfpn.action_net
    m, n = head.action_dim, head.n_particles
    queue = th.empty(1000, m, n)

    def written_out(latent: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        layer = head.logits_net
        logits = F.linear(latent, layer.weight, layer.bias).view(-1, m, n)
        log_w = F.log_softmax(logits, dim=-1)
        w = log_w.exp()
        queue.narrow(0, 0, 1).copy_(w)
        cdf = w.cumsum(dim=-1)
        idx = th.searchsorted(cdf, th.rand((*cdf.shape[:-1], 1))).clamp_max_(n - 1)
        loc, log_std = head.loc, head.log_std
        scale = log_std.exp()
        x = th.addcmul(loc, scale, th.randn(idx.shape)).gather(-1, idx)
        z = (x - loc) / scale
        joint = th.addcmul(log_w - log_std, z, z, value=-0.5)
        shift = joint.amax(dim=-1, keepdim=True)
        log_prob = (joint - shift).exp_().sum(dim=-1).log_().add_(shift.squeeze(-1) - HALF_LOG_2PI)
        return x.squeeze(-1), log_prob.sum(dim=-1)

    def package(policy: object, latent: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        dist = policy._get_action_dist_from_latent(latent)  # type: ignore[attr-defined]
        actions = dist.get_actions()
        return actions, dist.log_prob(actions)

    obs = th.randn(1, env.observation_space.shape[0])
    times: dict[str, list[float]] = {"pfpn (package)": [], "pfpn (written out)": [], "gaussian (SB3)": []}
    with th.inference_mode():
        latent = pfpn.mlp_extractor.forward_actor(obs)
        latent_g = gauss.mlp_extractor.forward_actor(obs)
        pfpn.action_dist.score_draws = True  # as the policy's forward sets it
        head._flags["tracking"] = True  # as inside collect_rollouts
        for r in range(rounds):
            order = list(times)
            for name in order if r % 2 == 0 else order[::-1]:
                if name == "pfpn (package)":
                    times[name].append(per_call(lambda: package(pfpn, latent)))
                elif name == "pfpn (written out)":
                    times[name].append(per_call(lambda: written_out(latent)))
                else:
                    times[name].append(per_call(lambda: package(gauss, latent_g)))
                head.flush_statistics()
    print(f"µs per acting step, median of {rounds} alternated rounds of 2000 calls (min-max):")
    for name, values in times.items():
        print(f"  {name:20s} {statistics.median(values):6.1f} ({min(values):.1f}-{max(values):.1f})")
    print(f"1-min load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
