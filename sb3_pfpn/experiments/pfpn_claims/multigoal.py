"""Gaussian vs PFPN vs DISCRETE PPO on the reference's multi-goal toy (issue 13, item 1).

The PFPN reference implementation (github xupei0610/PFPN, commit fc21ec1) trains PPO on its
``TwoDimensionBandit-v0`` (here ``sb3_pfpn/MultiGoal-v0``, see :mod:`sb3_pfpn.envs.multigoal`)
with ``settings/multigoal/multigoal_ppo_base.py``: gamma 0.9, separate actor and critic
``[128, 128]`` ReLU, rollouts of 512 states (one worker), minibatch 64, 1 epoch, lr 3e-4 for
both networks, advantage normalisation, GAE lambda 0.95, gradient-norm clip 1.0, value-loss
coefficient 0.5, no entropy bonus, PPO clip 0.2 (its default); PFPN with ``resample = -1``
(targets drawn among all particles) every 200 optimizer steps. :data:`PPO_KWARGS` and
:data:`POLICIES` carry these over. Our ``resample_interval`` counts acted states: 200 optimizer
steps at 512 / 64 = 8 per rollout are 25 rollouts, i.e. 12,800 acted states.

Deviations (stated, not hidden): SB3's orthogonal initialisation (the reference passes
``tf.constant_initializer`` as its weight initialiser, i.e. every weight starts at 0, which as
read leaves its ReLU hidden layers without gradient and its policy state-independent); SB3's
state-independent Gaussian log-std (the reference's is a state-dependent layer; both start at
std 1); one Adam optimizer over actor and critic (same lr). The reference leaves the particle
count to the command line; we use the package default, 10. DISCRETE uses 10 bins, the PFPN
particles' initial means: with the package default of 11 bins (a 0.2 grid) every reachable
position is a multiple of 0.2 and no goal (``(+-0.5, +-0.5)``, radius 0.1) can ever be reached.

Evaluation of every trained (policy, seed): the action density at the start state (every
policy here factorises over action dimensions, so the 2-D density is the outer product of the
per-dimension marginals, which are stored: PFPN's exact mixture density, the Gaussian's
density, DISCRETE's bin probabilities), ``n_eval_episodes`` stochastic rollouts and one
deterministic rollout (the env is deterministic), and which goal each rollout ends in.

Command line (``main``; ``scripts/multigoal.py`` runs it too): runs the missing (seed, policy)
pairs, then rebuilds the report (:mod:`.multigoal_report`). Example (the published run)::

    OMP_NUM_THREADS=1 nice -n 10 python -m sb3_pfpn.experiments.pfpn_claims multigoal --seeds 0 1 2 3 4 --timesteps 80000
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

import sb3_pfpn  # noqa: F401  (policy aliases and the envs)
from sb3_pfpn.benchmark.run import append_record, load_records, machine_info
from sb3_pfpn.common.discrete import DiscretizedDistribution, uniform_bins
from sb3_pfpn.common.distributions import PFPNDistribution
from sb3_pfpn.common.policies import PFPNActorCriticPolicy

__all__ = [
    "NET_KWARGS",
    "POLICIES",
    "PPO_KWARGS",
    "RESAMPLE_INTERVAL",
    "RolloutCurve",
    "goal_rollouts",
    "main",
    "run_experiment",
    "run_one",
    "start_marginals",
    "train",
]

#: Acted states between two resamplings: the reference's 200 optimizer steps at 8 per rollout of 512.
RESAMPLE_INTERVAL = 200 // (512 // 64) * 512
#: The reference's PPO settings (settings/multigoal/multigoal_ppo_base.py), the same for every policy.
PPO_KWARGS: dict[str, Any] = {
    "n_steps": 512,
    "batch_size": 64,
    "n_epochs": 1,
    "learning_rate": 3e-4,
    "gamma": 0.9,
    "gae_lambda": 0.95,
    "normalize_advantage": True,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 1.0,
}
#: Separate actor and critic MLPs, [128, 128] ReLU (the reference's network_opts).
NET_KWARGS: dict[str, Any] = {"net_arch": {"pi": [128, 128], "vf": [128, 128]}, "activation_fn": nn.ReLU}
#: name -> (policy alias, extra policy_kwargs).
POLICIES: dict[str, tuple[str, dict[str, Any]]] = {
    "gaussian": ("MlpPolicy", {}),
    "pfpn": ("PFPNMlpPolicy", {"n_particles": 10, "resample_interval": RESAMPLE_INTERVAL, "resample_targets": "all"}),
    "discrete": ("DiscretizedMlpPolicy", {"n_bins": 10}),
}


class RolloutCurve(BaseCallback):
    """Training curve: after every rollout, the mean return, length and success of the episodes it finished."""

    def __init__(self) -> None:
        super().__init__()
        self.curve: list[dict[str, float]] = []
        self._episodes: list[tuple[float, float, float]] = []

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                ep = info["episode"]
                self._episodes.append((float(ep["r"]), float(ep["l"]), float(info.get("is_success", False))))
        return True

    def _on_rollout_end(self) -> None:
        if self._episodes:
            r, length, success = np.mean(np.array(self._episodes), axis=0)
            self.curve.append(
                {
                    "timesteps": int(self.num_timesteps),
                    "mean_return": round(float(r), 4),
                    "mean_length": round(float(length), 3),
                    "success": round(float(success), 4),
                    "episodes": len(self._episodes),
                }
            )
        self._episodes = []


def train(policy: str, seed: int, env_id: str, timesteps: int) -> tuple[PPO, list[dict[str, float]]]:
    """Train one PPO model with the reference's settings.

    :param policy: a key of :data:`POLICIES`
    :param seed: seed of the model and the env
    :param env_id: ``sb3_pfpn/MultiGoal-v0`` or ``sb3_pfpn/MultiGoal1D-v0``
    :param timesteps: environment steps
    :return: the model and its per-rollout training curve
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; choose from {sorted(POLICIES)}")
    alias, extra = POLICIES[policy]
    env = make_vec_env(env_id, n_envs=1, seed=seed)
    model = PPO(alias, env, seed=seed, device="cpu", policy_kwargs={**NET_KWARGS, **extra}, **PPO_KWARGS)
    callback = RolloutCurve()
    model.learn(timesteps, callback=callback)
    return model, callback.curve


def start_marginals(model: PPO, env_id: str, n_grid: int = 241, span: float = 1.2) -> dict[str, Any]:
    """Per-dimension action marginals of the policy at the start state.

    :param model: a trained PPO model with a Gaussian, PFPN or DISCRETE policy
    :param env_id: its env (the start state is read from a reset)
    :param n_grid: grid points for the densities (continuous policies)
    :param span: the density grid covers raw actions in ``[-span, span]`` (actions are clipped to
        ``[-1, 1]`` by SB3 before the env sees them)
    :return: ``{"kind": "density" | "mass", "x": (G,) grid or (n_bins,) bin values,
        "p": (m, G) densities or (m, n_bins) probabilities}``
    """
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    policy = model.policy
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    m = space.shape[0]
    with th.no_grad():
        if isinstance(policy.action_dist, DiscretizedDistribution):
            dist = policy.get_distribution(policy.obs_to_tensor(obs)[0])
            categorical = dist.distribution
            assert isinstance(categorical, th.distributions.Categorical)
            probs = categorical.probs[0]  # (m, n_bins)
            bins = uniform_bins(space.low.astype(np.float64), space.high.astype(np.float64), probs.shape[-1])
            return {"kind": "mass", "x": bins[0].round(6).tolist(), "p": probs.numpy().round(6).tolist()}
        grid = th.linspace(-span, span, n_grid)
        obs_t = policy.obs_to_tensor(np.repeat(obs[None], n_grid, axis=0))[0]  # (G, d)
        dist = policy.get_distribution(obs_t)
        actions = grid[:, None].expand(n_grid, m)  # (G, m): the same grid in every dimension
        if isinstance(dist, PFPNDistribution):
            log_p = dist.distribution.log_prob_pre_tanh(actions)  # (G, m), exact mixture density
        elif isinstance(dist, DiagGaussianDistribution):
            log_p = dist.distribution.log_prob(actions)  # (G, m)
        else:
            raise TypeError(f"start_marginals knows Gaussian, PFPN and DISCRETE policies, got {type(dist).__name__}")
    return {"kind": "density", "x": grid.numpy().round(6).tolist(), "p": log_p.exp().T.numpy().round(6).tolist()}


def goal_rollouts(model: PPO, env_id: str, n_episodes: int, deterministic: bool, seed: int = 0) -> dict[str, Any]:
    """Roll the policy out from the start state and count the goals it ends in.

    :param model: a trained model
    :param env_id: its env
    :param n_episodes: episodes
    :param deterministic: SB3's deterministic action (PFPN: the highest-weight particle's mean)
    :param seed: seeds torch's sampler and the env resets (``seed + episode``)
    :return: ``goal_counts`` (k,) episodes ending in each goal, ``unreached`` (cut at the time
        limit), ``distinct_goals`` (goals reached at least once), ``distinct_goals_5pct``
        (reached in at least 5% of the episodes), mean return and length, and every path
        (positions, ``(length + 1, d)`` each)
    """
    env = gym.make(env_id)
    n_goals = len(env.unwrapped.goals)  # type: ignore[attr-defined]
    th.manual_seed(seed)
    counts, returns, lengths, paths = np.zeros(n_goals, dtype=int), [], [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        path, total, done = [obs.tolist()], 0.0, False
        terminated = False
        while not done:
            action, _ = model.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, info = env.step(action)
            path.append(np.round(obs, 4).tolist())
            total += float(reward)
            done = terminated or truncated
        if terminated:
            counts[info["goal"]] += 1
        returns.append(total)
        lengths.append(len(path) - 1)
        paths.append(path)
    return {
        "episodes": n_episodes,
        "goal_counts": counts.tolist(),
        "unreached": int(n_episodes - counts.sum()),
        "distinct_goals": int((counts > 0).sum()),
        "distinct_goals_5pct": int((counts >= 0.05 * n_episodes).sum()),
        "mean_return": round(float(np.mean(returns)), 4),
        "mean_length": round(float(np.mean(lengths)), 3),
        "paths": paths,
    }


def _particles(model: PPO) -> dict[str, Any]:
    """PFPN only: final particle means and stds ``(m, n)`` and the particles resampled in all."""
    policy = model.policy
    if not isinstance(policy, PFPNActorCriticPolicy):
        return {}
    loc, std = policy.get_particles()
    head = policy.action_net
    return {
        "particles": {
            "loc": loc.numpy().round(4).tolist(),
            "std": std.numpy().round(4).tolist(),
            "resampled_total": int(head.n_resampled),
        }
    }


def run_one(
    policy: str, seed: int, env_id: str, timesteps: int, n_eval_episodes: int = 200, n_paths: int = 20
) -> dict[str, Any]:
    """Train and evaluate one (policy, seed); the JSON-ready record.

    :param policy: a key of :data:`POLICIES`
    :param seed: training seed (the stochastic evaluation uses ``seed + 10_000``)
    :param env_id: the env
    :param timesteps: training steps
    :param n_eval_episodes: stochastic evaluation episodes
    :param n_paths: stochastic paths kept in the record (for the figure)
    :return: the record (settings, curve, marginals, rollout summaries, machine, wall time)
    """
    th.set_num_threads(1)
    start = time.time()
    model, curve = train(policy, seed, env_id, timesteps)
    wall = time.time() - start
    stochastic = goal_rollouts(model, env_id, n_eval_episodes, deterministic=False, seed=seed + 10_000)
    deterministic = goal_rollouts(model, env_id, 1, deterministic=True, seed=seed + 10_000)
    stochastic["paths"] = stochastic["paths"][:n_paths]
    alias, extra = POLICIES[policy]
    return {
        "env_id": env_id,
        "policy": policy,
        "policy_alias": alias,
        "policy_kwargs": dict(extra),
        "seed": seed,
        "timesteps": timesteps,
        "ppo_kwargs": PPO_KWARGS,
        "curve": curve,
        "start_marginals": start_marginals(model, env_id),
        "stochastic": stochastic,
        "deterministic": deterministic,
        **_particles(model),
        "train_wall_s": round(wall, 1),
        "load_avg_1m": round(os.getloadavg()[0], 2),
        "machine": machine_info(),
    }


def run_experiment(
    out: str | Path,
    env_id: str = "sb3_pfpn/MultiGoal-v0",
    policies: Sequence[str] = tuple(POLICIES),
    seeds: Iterable[int] = range(5),
    timesteps: int = 80_000,
    n_eval_episodes: int = 200,
    on_record: Any = None,
) -> list[dict[str, Any]]:
    """Run every missing (seed, policy), seeds outermost, appending one JSON line per finished run.

    A (env, policy, seed, timesteps) already in ``out`` is skipped, so an interrupted run resumes.

    :param out: the JSONL results file
    :param env_id: the env
    :param policies: keys of :data:`POLICIES`
    :param seeds: training seeds
    :param timesteps: training steps per run
    :param n_eval_episodes: stochastic evaluation episodes per run
    :param on_record: called with every new record after it is written (e.g. to rebuild the report)
    :return: every record of ``out`` for this env and budget
    """
    unknown = [p for p in policies if p not in POLICIES]
    if unknown:
        raise ValueError(f"unknown policies {unknown}; choose from {sorted(POLICIES)}")

    def key(r: dict[str, Any]) -> tuple[str, str, int, int]:
        return (r["env_id"], r["policy"], int(r["seed"]), int(r["timesteps"]))

    done = {key(r) for r in load_records(out)}
    for seed in seeds:
        for policy in policies:
            if (env_id, policy, int(seed), int(timesteps)) in done:
                continue
            record = run_one(policy, int(seed), env_id, timesteps, n_eval_episodes)
            append_record(out, record)
            if on_record is not None:
                on_record(record)
    return [r for r in load_records(out) if r["env_id"] == env_id and r["timesteps"] == timesteps]


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, run the missing (seed, policy) pairs, rebuild the report."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="sb3_pfpn/MultiGoal-v0", help="sb3_pfpn/MultiGoal-v0 or sb3_pfpn/MultiGoal1D-v0")
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--timesteps", type=int, default=80_000)
    parser.add_argument("--eval-episodes", type=int, default=200, help="stochastic evaluation episodes per run")
    parser.add_argument("--out", default="benchmarks/results/multigoal/multigoal.jsonl", help="JSONL records (resumable)")
    parser.add_argument("--figures", default="docs/figures", help="where the multigoal_*.png figures go")
    parser.add_argument("--report-only", action="store_true", help="rebuild the report from the records, train nothing")
    args = parser.parse_args(argv)

    if not args.report_only:
        run_experiment(args.out, args.env, args.policies, args.seeds, args.timesteps, args.eval_episodes)
    from sb3_pfpn.experiments.pfpn_claims.multigoal_report import write_report

    write_report(args.out, args.env, args.timesteps, args.figures)


if __name__ == "__main__":
    main()
