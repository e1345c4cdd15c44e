"""DPG paper, section 5.2: COPDAC-Q vs a stochastic actor-critic on the same tile-coded features.

COPDAC-Q is :class:`sb3_pfpn.DPG` with ``LinearPolicy`` (incremental updates); the stochastic
actor-critic is SB3's A2C with a linear Gaussian actor and a linear baseline on the same
:class:`~sb3_pfpn.TileCoding` features (``net_arch=[]``), its std initialised to half the legal
action range (the paper's setting). Rewards are normalised for both (``VecNormalize``,
``norm_obs=False`` so the tiles keep their ranges). Each (algo, env, seed) is one job; finished
runs are appended to ``<out>/dpg_tasks.jsonl`` (a job already there is skipped), then the table
``dpg_tasks.md`` and one PNG per env are rebuilt with ``compare_learning``'s helpers.

Example::

    python scripts/dpg_standard_tasks.py --envs Pendulum-v1 MountainCarContinuous-v0 --seeds 0 1 2 --timesteps 30000
"""

from __future__ import annotations

import argparse
import json
import statistics
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from bench_throughput import machine_info
from compare_learning import PeriodicEval, auc, load_runs, plot
from stable_baselines3 import A2C
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import sb3_pfpn  # noqa: F401  (registers the puddle world)
from sb3_pfpn import DPG, TileCoding

GAMMA = {"sb3_pfpn/PuddleWorld-v0": 0.999}
FEATURES: dict[str, Any] = dict(features_extractor_class=TileCoding, features_extractor_kwargs=dict(n_tilings=8, n_tiles=6))
#: COPDAC-Q step sizes (default behaviour noise: std 0.1 of the half-range); not tuned beyond a smoke check.
DPG_KWARGS: dict[str, Any] = dict(alpha_theta=1e-3, alpha_w=1e-2, alpha_v=1e-2)
#: A2C settings: linear actor and critic on the features, std = half the action range.
A2C_KWARGS: dict[str, Any] = dict(learning_rate=1e-3, n_steps=8)


def run_job(algo: str, env_id: str, seed: int, timesteps: int, eval_freq: int, eval_episodes: int) -> dict[str, Any]:
    """Train one model with periodic deterministic evaluation (in a worker process)."""
    th.set_num_threads(1)
    gamma = GAMMA.get(env_id, 0.99)
    env = VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), norm_obs=False, norm_reward=True, gamma=gamma)
    eval_env = VecNormalize(
        make_vec_env(env_id, n_envs=1, seed=seed + 10_000), norm_obs=False, norm_reward=False, training=False
    )
    half_range = float(np.mean(env.action_space.high - env.action_space.low) / 2)
    if algo == "copdac_q":
        model = DPG("LinearPolicy", env, gamma=gamma, policy_kwargs=FEATURES, seed=seed, device="cpu", **DPG_KWARGS)
    else:
        kwargs = dict(FEATURES, net_arch=[], log_std_init=float(np.log(half_range)))
        model = A2C("MlpPolicy", env, gamma=gamma, policy_kwargs=kwargs, seed=seed, device="cpu", **A2C_KWARGS)
    callback = PeriodicEval(eval_env, eval_freq, eval_episodes)
    model.learn(timesteps, callback=callback)
    curve = callback.curve
    return {
        "policy": algo,
        "env": env_id,
        "seed": seed,
        "timesteps": timesteps,
        "eval_freq": eval_freq,
        "curve": curve,
        "final_return": curve[-1]["mean_return"],
        "auc": auc(curve),
        "machine": machine_info(),
    }


def table(args: argparse.Namespace, runs: list[dict[str, Any]]) -> list[str]:
    """The markdown table of final returns and AUCs."""
    info = machine_info()
    lines = [
        "# DPG paper 5.2: COPDAC-Q vs A2C on the same tile-coded linear features",
        "",
        f"- command (last): `{info['command']}`; date: {info['date']}; machine: {info['cpu_model']}, "
        f"{info['cpu_count']} cores",
        f"- {args.timesteps} steps per run; tile coding {FEATURES['features_extractor_kwargs']}; rewards normalised "
        f"(VecNormalize, eval on raw rewards); COPDAC-Q {DPG_KWARGS}, behaviour noise std 0.1 of the half-range; "
        f"A2C {A2C_KWARGS}, std = half the range; deterministic eval every {args.eval_freq} steps, "
        f"{args.eval_episodes} episodes. **Step sizes are not tuned.**",
        "",
        "| env | algorithm | seeds | final return median (min-max) | mean AUC |",
        "|---|---|---|---|---|",
    ]
    for env_id in args.envs:
        for algo in args.algos:
            rs = [r for r in runs if r["env"] == env_id and r["policy"] == algo]
            if rs:
                finals = [r["final_return"] for r in rs]
                lines.append(
                    f"| {env_id} | {algo} | {len(rs)} | {statistics.median(finals):.1f} "
                    f"({min(finals):.1f} to {max(finals):.1f}) | {statistics.mean(r['auc'] for r in rs):.1f} |"
                )
    return lines


def main() -> None:
    """Run the missing jobs, append them, rebuild the table and the plots."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["MountainCarContinuous-v0", "Pendulum-v1", "sb3_pfpn/PuddleWorld-v0"])
    parser.add_argument("--algos", nargs="+", default=["copdac_q", "a2c"], choices=["copdac_q", "a2c"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--eval-freq", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out-dir", default="benchmarks/results")
    args = parser.parse_args()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jsonl = out / "dpg_tasks.jsonl"
    done = {(r["policy"], r["env"], r["seed"], r["timesteps"]) for r in load_runs(jsonl)}
    jobs = [(a, e, s) for e in args.envs for a in args.algos for s in args.seeds if (a, e, s, args.timesteps) not in done]
    print(f"{len(jobs)} jobs to run", flush=True)
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(run_job, a, e, s, args.timesteps, args.eval_freq, args.eval_episodes) for a, e, s in jobs]
        for future in as_completed(futures):
            record = future.result()
            with jsonl.open("a", encoding="utf-8") as f:
                f.write(json.dumps(record) + "\n")
            print(f"{record['policy']} {record['env']} seed {record['seed']}: final {record['final_return']:.1f}", flush=True)
    runs = [r for r in load_runs(jsonl) if r["timesteps"] == args.timesteps and r["eval_freq"] == args.eval_freq]
    for env_id in args.envs:
        env_runs = [r for r in runs if r["env"] == env_id]
        plot(out / f"dpg_tasks_{env_id.replace('/', '_')}.png", "COPDAC-Q vs A2C", env_id, env_runs, args.algos)
    lines = table(args, runs)
    (out / "dpg_tasks.md").write_text("\n".join([*lines, ""]), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
