"""Short learning comparison: SB3's Gaussian ``MlpPolicy`` vs ``PFPNMlpPolicy`` (the quick tier of docs/guide/benchmark.md).

``--algo ppo`` (default) or ``--algo sac``; SAC uses rl-baselines3-zoo's Pendulum-v1 SAC settings
(:data:`SAC_KWARGS`: one env, no normalisation, lr 1e-3, SB3 defaults otherwise).

Every (policy, seed) is one independent job; ``--workers`` jobs run in parallel processes,
each with ``torch.set_num_threads(1)``. The hyperparameters (:data:`PPO_KWARGS`, the same for
every policy) are rl-baselines3-zoo's Pendulum-v1 PPO ones without gSDE: 4 envs
(``make_vec_env``), ``VecNormalize`` on observations and rewards, n_steps 1024, batch 64,
10 epochs, lr 1e-3, gamma 0.9, GAE 0.95, clip 0.2, no entropy bonus; SB3's default network
(``[64, 64]`` tanh, separate actor and critic). PFPN adds only ``n_particles``.

Evaluation: the deterministic policy on a separate single env (seed ``seed + 10_000``) wrapped in a
``VecNormalize`` with the training statistics (``training=False, norm_reward=False``), ``--eval-episodes``
episodes at step 0 and every ``--eval-freq`` steps. Area under the curve (AUC) is the
trapezoidal integral of the mean eval return over timesteps divided by the timesteps, i.e. the
time-averaged return.

Each finished run is appended as one JSON line to ``<out>/learning_ppo_<env>.jsonl``; a
(policy, seed, timesteps) already there is skipped, so reruns with more seeds add up. Then the
table ``<out>/learning_ppo_<env>.md`` and the plot ``<out>/learning_ppo_<env>.png`` are rebuilt
from every line of the file with the requested timesteps. ``scripts/compare_learning.py`` runs it too.

Example::

    python -m sb3_pfpn.experiments.pfpn_claims quick_tier --env Pendulum-v1 --seeds 0 1 2 --timesteps 100000 \\
        --policies gaussian pfpn
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import sb3_pfpn  # noqa: F401  (registers PFPNMlpPolicy)
from sb3_pfpn.benchmark.run import PeriodicEval, append_record, auc, load_records, machine_info

matplotlib.use("Agg")
import matplotlib.pyplot as plt

__all__ = [
    "ALGOS",
    "NORM_KWARGS",
    "N_ENVS",
    "POLICIES",
    "PPO_KWARGS",
    "SAC_KWARGS",
    "main",
    "plot",
    "policy_label",
    "run_job",
    "summarize",
    "write_markdown",
]

#: Environments per training run (``make_vec_env``).
N_ENVS = 4
#: PPO settings, identical for every policy (zoo Pendulum-v1 PPO without gSDE).
PPO_KWARGS: dict[str, Any] = {
    "n_steps": 1024,
    "batch_size": 64,
    "n_epochs": 10,
    "learning_rate": 1e-3,
    "gamma": 0.9,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "use_sde": False,
}
#: SAC settings, identical for every policy (zoo Pendulum-v1 SAC).
SAC_KWARGS: dict[str, Any] = {"learning_rate": 1e-3}
#: ``VecNormalize`` settings of the training envs (``gamma`` as PPO's).
NORM_KWARGS: dict[str, Any] = {"norm_obs": True, "norm_reward": True, "gamma": 0.9}
#: ``--algo`` -> (class, hyperparameters, number of envs, VecNormalize on or off).
ALGOS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any], int, bool]] = {
    "ppo": (PPO, PPO_KWARGS, N_ENVS, True),
    "sac": (SAC, SAC_KWARGS, 1, False),
}
#: ``--policies`` name -> SB3 policy alias; ``pfpn`` also gets ``n_particles``.
POLICIES: dict[str, str] = {"gaussian": "MlpPolicy", "pfpn": "PFPNMlpPolicy"}


def policy_label(policy: str, n_particles: int, temperature: float | None = None) -> str:
    """``gaussian``, ``pfpn<n>`` or, with a Gumbel-softmax temperature, ``pfpn<n>[temperature=<t>]``."""
    if policy != "pfpn":
        return policy
    return f"pfpn{n_particles}" + (f"[temperature={temperature:g}]" if temperature is not None else "")


def run_job(
    algo: str,
    env_id: str,
    policy: str,
    n_particles: int,
    seed: int,
    timesteps: int,
    eval_freq: int,
    eval_episodes: int,
    temperature: float | None = None,
) -> dict[str, Any]:
    """Train one model with periodic evaluation (runs in a worker process).

    :param temperature: PFPN SAC's Gumbel-softmax temperature (None: the policy's default 1.0)
    :return: the run's record (one JSON line)
    """
    th.set_num_threads(1)
    algo_class, algo_kwargs, n_envs, normalize = ALGOS[algo]
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    eval_env = make_vec_env(env_id, n_envs=1, seed=seed + 10_000)
    if normalize:
        env = VecNormalize(env, **NORM_KWARGS)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    policy_kwargs: dict[str, Any] = {"n_particles": n_particles} if policy == "pfpn" else {}
    if policy == "pfpn" and temperature is not None:
        policy_kwargs["temperature"] = temperature
    model = algo_class(POLICIES[policy], env, policy_kwargs=policy_kwargs, seed=seed, device="cpu", verbose=0, **algo_kwargs)
    callback = PeriodicEval(eval_env, eval_freq, eval_episodes)
    start = time.perf_counter()
    model.learn(timesteps, callback=callback)
    wall_s = time.perf_counter() - start
    return {
        "env": env_id,
        "policy": policy_label(policy, n_particles, temperature if policy == "pfpn" else None),
        "sb3_policy": POLICIES[policy],
        "policy_kwargs": policy_kwargs,
        "seed": seed,
        "timesteps": timesteps,
        "algo": algo,
        "n_envs": n_envs,
        "algo_kwargs": algo_kwargs,
        "vecnormalize": NORM_KWARGS if normalize else None,
        "eval_freq": eval_freq,
        "eval_episodes": eval_episodes,
        "curve": callback.curve,
        "final_return": callback.curve[-1]["mean_return"],
        "auc": auc(callback.curve),
        "wall_s": wall_s,
        "machine": machine_info(),
    }


def summarize(runs: list[dict[str, Any]], labels: list[str]) -> list[dict[str, Any]]:
    """Per policy: seeds, median and min–max final return, mean AUC."""
    rows = []
    for label in labels:
        rs = sorted((r for r in runs if r["policy"] == label), key=lambda r: r["seed"])
        if not rs:
            continue
        finals = [r["final_return"] for r in rs]
        rows.append(
            {
                "policy": label,
                "seeds": [r["seed"] for r in rs],
                "final_median": statistics.median(finals),
                "final_min": min(finals),
                "final_max": max(finals),
                "auc_mean": statistics.mean(r["auc"] for r in rs),
                "finals": finals,
                "wall_s_median": statistics.median(r["wall_s"] for r in rs),
            }
        )
    return rows


def write_markdown(path: Path, env_id: str, args: argparse.Namespace, rows: list[dict[str, Any]]) -> None:
    """The learning table, with command, date, machine, versions and hyperparameters."""
    info = machine_info()
    _, algo_kwargs, n_envs, _ = ALGOS[args.algo]
    if args.algo == "ppo":
        setup = (
            f"PPO ({args.timesteps} steps, {n_envs} envs via make_vec_env, VecNormalize {NORM_KWARGS}): {algo_kwargs}; "
            "SB3 default network ([64, 64] tanh, separate pi/vf, ortho_init); PFPN adds only n_particles"
        )
    else:
        setup = (
            f"{args.algo.upper()} ({args.timesteps} steps, {n_envs} env, no normalisation): {algo_kwargs}, SB3 defaults "
            "otherwise (network [256, 256] ReLU); PFPN adds only n_particles (and the temperature its label names)"
        )
    lines = [
        f"# {args.algo.upper()} learning on {env_id}: Gaussian `MlpPolicy` vs `PFPNMlpPolicy`",
        "",
        f"- command (last): `{info['command']}`",
        f"- date (table written): {info['date']}; each run's own date, machine and versions are in the JSONL file",
        f"- machine: {info['cpu_model']}, {info['cpu_count']} cores, {info['platform']}; "
        f"{args.workers} runs in parallel, torch.set_num_threads(1) each",
        f"- versions: python {info['python']}, torch {info['torch']}, stable-baselines3 {info['stable_baselines3']}, "
        f"gymnasium {info['gymnasium']}, sb3_pfpn {info['sb3_pfpn']}",
        f"- {setup}",
        "- eval: deterministic policy, separate env (with the training VecNormalize stats, training=False, "
        f"norm_reward=False, when normalised), {args.eval_episodes} episodes at step 0 and every {args.eval_freq} steps; "
        "final = last evaluation; AUC = trapezoidal area under the mean-return curve / timesteps",
        "",
        "| policy | seeds | final return median | final return min-max | mean AUC | per-seed final | wall s/run (median) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        per_seed = ", ".join(f"{f:.0f}" for f in row["finals"])
        lines.append(
            f"| {row['policy']} | {len(row['seeds'])} | {row['final_median']:.1f} | {row['final_min']:.1f} to "
            f"{row['final_max']:.1f} | {row['auc_mean']:.1f} | {per_seed} | {row['wall_s_median']:.0f} |"
        )
    lines += ["", f"Curves: `{path.with_suffix('.png').name}`; raw records: `{path.with_suffix('.jsonl').name}`.", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def plot(path: Path, algo: str, env_id: str, runs: list[dict[str, Any]], labels: list[str]) -> None:
    """Median across seeds of the mean eval return, min–max shaded, one line per policy."""
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for label in labels:
        rs = [r for r in runs if r["policy"] == label]
        if not rs:
            continue
        x = np.array([p["timesteps"] for p in rs[0]["curve"]])
        y = np.array([[p["mean_return"] for p in r["curve"]] for r in rs])
        (line,) = ax.plot(x, np.median(y, axis=0), label=f"{label} ({len(rs)} seeds)")
        ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=line.get_color(), alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("deterministic eval return (mean of episodes)")
    ax.set_title(f"{algo.upper()} on {env_id}: median across seeds, min-max shaded")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line flags."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=sorted(ALGOS), default="ppo", help="algorithm")
    parser.add_argument("--env", default="Pendulum-v1", help="gymnasium env id")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds")
    parser.add_argument("--timesteps", type=int, default=100_000, help="training steps per run")
    parser.add_argument("--policies", nargs="+", choices=sorted(POLICIES), default=["gaussian", "pfpn"], help="policies")
    parser.add_argument("--n-particles", type=int, default=10, help="PFPN particles per action dimension")
    parser.add_argument(
        "--temperature", type=float, default=None, help="PFPN SAC's Gumbel-softmax temperature (default: the policy's 1.0)"
    )
    parser.add_argument("--eval-freq", type=int, default=10_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    parser.add_argument("--workers", type=int, default=2, help="parallel processes")
    parser.add_argument("--out-dir", default="benchmarks/results/pendulum", help="where the JSONL, markdown and PNG go")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Run the missing jobs in parallel, append each as it finishes, rebuild table and plot."""
    args = parse_args(argv)
    if args.temperature is not None and (args.algo != "sac" or args.temperature <= 0):
        raise SystemExit("--temperature is PFPN SAC's Gumbel-softmax temperature: a positive number with --algo sac")
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"learning_{args.algo}_{args.env}"
    jsonl = out / f"{stem}.jsonl"
    done = {(r["policy"], r["seed"], r["timesteps"]) for r in load_records(jsonl)}
    jobs = [
        (p, s)
        for s in args.seeds
        for p in args.policies
        if (policy_label(p, args.n_particles, args.temperature), s, args.timesteps) not in done
    ]
    print(f"{len(jobs)} jobs to run, {len(args.seeds) * len(args.policies) - len(jobs)} already in {jsonl}", flush=True)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {
            pool.submit(
                run_job,
                args.algo,
                args.env,
                p,
                args.n_particles,
                s,
                args.timesteps,
                args.eval_freq,
                args.eval_episodes,
                args.temperature,
            ): (p, s)
            for p, s in jobs
        }
        for future in as_completed(futures):
            record = future.result()
            append_record(jsonl, record)
            print(
                f"{record['policy']:>9} seed {record['seed']}: final {record['final_return']:8.1f}, "
                f"AUC {record['auc']:8.1f}, {record['wall_s']:.0f} s",
                flush=True,
            )
    # Every seed in the file counts (reruns add up); curves must share the evaluation grid.
    runs = [r for r in load_records(jsonl) if r["timesteps"] == args.timesteps and r["eval_freq"] == args.eval_freq]
    # every policy in the file at this budget gets a row, the Gaussian first
    labels = sorted({r["policy"] for r in runs}, key=lambda label: (label != "gaussian", label))
    rows = summarize(runs, labels)
    write_markdown(out / f"{stem}.md", args.env, args, rows)
    plot(out / f"{stem}.png", args.algo, args.env, runs, labels)
    print((out / f"{stem}.md").read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
