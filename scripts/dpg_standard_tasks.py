"""DPG paper, section 5.2: COPDAC-Q vs a stochastic actor-critic on the same tile-coded features.

COPDAC-Q is :class:`sb3_pfpn.DPG` with ``LinearPolicy`` (incremental updates) and Gaussian behaviour
noise; the stochastic actor-critic is SB3's A2C with a linear Gaussian actor and a linear baseline on
the same :class:`~sb3_pfpn.TileCoding` features (``net_arch=[]``), its std initialised to half the
legal action range (the paper's setting). Rewards are normalised for both (``VecNormalize``,
``norm_obs=False`` so the tiles keep their ranges).

Step sizes are chosen on a grid: COPDAC-Q takes every combination of ``--alpha-theta``, ``--alpha-w``,
``--alpha-v`` (default: alpha_v = alpha_w) and ``--noise-std`` (behaviour std as a fraction of the
half-range); A2C takes every ``--a2c-lr``. Each (algo, env, config, seed) is one job; finished runs
are appended to ``<out>/dpg_tasks.jsonl`` with their config (a job already there with the same
timesteps and eval settings is skipped; records written before configs were recorded read as the
default config). A COPDAC-Q run that raises :class:`~sb3_pfpn.dpg.DivergenceError` is recorded as
diverged (final return and AUC null) and its config ranks below every config that did not diverge.

Selection rule: per (env, algo), the config with the best mean AUC over the ``--seeds`` (alias
``--select-seeds``) among configs run on all of them. Reporting that config on the same seeds is
optimistic (the maximum of noisy means is biased up); with ``--report-seeds`` the best config is
rerun on those other seeds and the main table reports them. ``dpg_tasks.md`` (best config per
(env, algo) with per-seed finals, then every config's mean AUC) and one PNG per env (best config of
each algorithm) are rebuilt from every record with the requested timesteps and eval settings.

Recommended grid (8 COPDAC-Q and 2 A2C configs x 3 envs, selected on 5 seeds, reported on 5 more;
not run yet)::

    python scripts/dpg_standard_tasks.py --timesteps 100000 --eval-freq 10000 --eval-episodes 5 \\
        --alpha-theta 1e-3 1e-2 --alpha-w 1e-2 1e-1 --noise-std 0.1 0.3 --a2c-lr 1e-3 1e-2 \\
        --seeds 0 1 2 3 4 --report-seeds 5 6 7 8 9

Cost on this 2-core machine (2 workers), estimated from the preliminary run's records (they have no
``wall_s``: job times are the gaps between their finish dates; 30k steps, 4 evaluations x 3 episodes):
COPDAC-Q took 85-107 s per job (about 3 ms per training step, with 2 jobs sharing the 2 cores;
evaluation is a small part), A2C 21-58 s. At that pace a 100k-step job with 11 x 5 evaluation
episodes is about 6 min (COPDAC-Q) and 2 min (A2C), so the grid's 120 + 15 COPDAC-Q and
30 + 15 A2C jobs take about (135 x 6 + 45 x 2) / 2 min = 7.5 hours; about 4 hours if DPG runs at
the 600-800 updates/s measured alone. Diverging configs stop early. New records carry ``wall_s``.

The preliminary (untuned) run::

    python scripts/dpg_standard_tasks.py --seeds 0 1 2 --timesteps 30000 --eval-freq 10000 --eval-episodes 3
"""

from __future__ import annotations

import argparse
import math
import shlex
import statistics
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from compare_learning import plot
from stable_baselines3 import A2C
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecNormalize

import sb3_pfpn  # noqa: F401  (registers the puddle world)
from sb3_pfpn import DPG, TileCoding
from sb3_pfpn.benchmark.run import PeriodicEval, append_record, auc, machine_info
from sb3_pfpn.benchmark.run import load_records as load_jsonl
from sb3_pfpn.dpg import DivergenceError

ALGOS = ("copdac_q", "a2c")
GAMMA = {"sb3_pfpn/PuddleWorld-v0": 0.999}
FEATURES: dict[str, Any] = dict(features_extractor_class=TileCoding, features_extractor_kwargs=dict(n_tilings=8, n_tiles=6))
#: The config of each algorithm before the grid existed (what records without a ``config`` ran with).
DEFAULT_CONFIG: dict[str, dict[str, float]] = {
    "copdac_q": {"alpha_theta": 1e-3, "alpha_w": 1e-2, "alpha_v": 1e-2, "noise_std": 0.1},
    "a2c": {"learning_rate": 1e-3},
}
#: A2C settings besides the learning rate: linear actor and critic on the features, std = half the range.
A2C_KWARGS: dict[str, Any] = dict(n_steps=8)
#: ``--eval-episodes`` default of the script that wrote records without ``eval_episodes``.
OLD_EVAL_EPISODES = 5

Config = dict[str, float]
Job = tuple[str, str, Config, int, int, int, int]  # algo, env, config, seed, timesteps, eval_freq, eval_episodes


def config_label(config: Config) -> str:
    """``alpha_theta=0.001 alpha_w=0.01 ...``, for tables and legends."""
    return " ".join(f"{k}={v:g}" for k, v in config.items())


def config_key(config: Config) -> tuple[tuple[str, float], ...]:
    """A hashable, order-independent form of a config."""
    return tuple(sorted(config.items()))


def grid(algo: str, args: argparse.Namespace) -> list[Config]:
    """Every step-size config of ``algo`` on the command line's grid."""
    if algo == "a2c":
        return [{"learning_rate": lr} for lr in args.a2c_lr]
    return [
        {"alpha_theta": at, "alpha_w": aw, "alpha_v": av, "noise_std": ns}
        for at in args.alpha_theta
        for aw in args.alpha_w
        for av in args.alpha_v or [aw]
        for ns in args.noise_std
    ]


def normalize_record(record: dict[str, Any]) -> dict[str, Any]:
    """Fill the fields that older records lack: the default config, eval episodes (from the command), diverged."""
    record = dict(record)
    record.setdefault("config", DEFAULT_CONFIG[record["policy"]])
    record.setdefault("diverged", False)
    if "eval_episodes" not in record:
        tokens = shlex.split(record.get("machine", {}).get("command", ""))
        episodes = OLD_EVAL_EPISODES
        for i, token in enumerate(tokens):
            if token == "--eval-episodes" and i + 1 < len(tokens):
                episodes = int(tokens[i + 1])
            elif token.startswith("--eval-episodes="):
                episodes = int(token.split("=", 1)[1])
        record["eval_episodes"] = episodes
    return record


def job_key(algo: str, env_id: str, config: Config, seed: int, timesteps: int, eval_freq: int, eval_episodes: int) -> tuple:
    """What makes two runs the same job."""
    return (algo, env_id, config_key(config), seed, timesteps, eval_freq, eval_episodes)


def record_key(r: dict[str, Any]) -> tuple:
    """:func:`job_key` of a (normalised) record."""
    return job_key(r["policy"], r["env"], r["config"], r["seed"], r["timesteps"], r["eval_freq"], r["eval_episodes"])


def load_records(path: Path) -> list[dict[str, Any]]:
    """Every record of the JSONL file, normalised (none if the file does not exist)."""
    return [normalize_record(r) for r in load_jsonl(path)]


def run_job(
    algo: str, env_id: str, config: Config, seed: int, timesteps: int, eval_freq: int, eval_episodes: int
) -> dict[str, Any]:
    """Train one model with periodic deterministic evaluation (in a worker process).

    :return: the run's record; a DPG :class:`DivergenceError` gives ``diverged=True`` and null final return and AUC
    """
    th.set_num_threads(1)
    gamma = GAMMA.get(env_id, 0.99)
    env = VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), norm_obs=False, norm_reward=True, gamma=gamma)
    eval_env = VecNormalize(
        make_vec_env(env_id, n_envs=1, seed=seed + 10_000), norm_obs=False, norm_reward=False, training=False
    )
    half_range = float(np.mean(env.action_space.high - env.action_space.low) / 2)
    if algo == "copdac_q":
        m = env.action_space.shape[0]
        alphas = {k: config[k] for k in ("alpha_theta", "alpha_w", "alpha_v")}
        # The noise acts in DPG's scaled action space [-1, 1], so its std is a fraction of the half-range.
        noise = NormalActionNoise(np.zeros(m), config["noise_std"] * np.ones(m))
        model = DPG(
            "LinearPolicy", env, gamma=gamma, action_noise=noise, policy_kwargs=FEATURES, seed=seed, device="cpu", **alphas
        )
    else:
        kwargs = dict(FEATURES, net_arch=[], log_std_init=float(np.log(half_range)))
        model = A2C(
            "MlpPolicy",
            env,
            gamma=gamma,
            learning_rate=config["learning_rate"],
            policy_kwargs=kwargs,
            seed=seed,
            device="cpu",
            **A2C_KWARGS,
        )
    callback = PeriodicEval(eval_env, eval_freq, eval_episodes)
    start = time.perf_counter()
    error = None
    try:
        model.learn(timesteps, callback=callback)
    except DivergenceError as exc:
        error = str(exc)
    curve = callback.curve
    return {
        "policy": algo,
        "env": env_id,
        "config": config,
        "seed": seed,
        "timesteps": timesteps,
        "eval_freq": eval_freq,
        "eval_episodes": eval_episodes,
        "curve": curve,
        "diverged": error is not None,
        "error": error,
        "final_return": None if error else curve[-1]["mean_return"],
        "auc": None if error else auc(curve),
        "wall_s": time.perf_counter() - start,
        "machine": machine_info(),
    }


def rank_configs(runs: list[dict[str, Any]], env_id: str, algo: str, seeds: list[int]) -> list[dict[str, Any]]:
    """Every config of (env, algo) on ``seeds``, best first.

    Order: configs with no diverged seed first, then those run on every seed in ``seeds``, then by mean AUC
    (a config with a diverged seed has mean AUC -inf, i.e. is worst).
    """
    by_config: dict[tuple, list[dict[str, Any]]] = {}
    for r in runs:
        if r["env"] == env_id and r["policy"] == algo and r["seed"] in seeds:
            by_config.setdefault(config_key(r["config"]), []).append(r)
    rows = []
    for rs in by_config.values():
        rs = sorted(rs, key=lambda r: r["seed"])
        n_diverged = sum(r["diverged"] for r in rs)
        rows.append(
            {
                "config": rs[0]["config"],
                "seeds": [r["seed"] for r in rs],
                "n_diverged": n_diverged,
                "complete": set(seeds) <= {r["seed"] for r in rs},
                "auc_mean": -math.inf if n_diverged else statistics.mean(r["auc"] for r in rs),
            }
        )
    return sorted(rows, key=lambda row: (row["n_diverged"] == 0, row["complete"], row["auc_mean"]), reverse=True)


def best_runs(
    runs: list[dict[str, Any]], env_id: str, algo: str, select_seeds: list[int], report_seeds: list[int]
) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """The best config of (env, algo) selected on ``select_seeds`` and its records on ``report_seeds``."""
    ranking = rank_configs(runs, env_id, algo, select_seeds)
    if not ranking:
        return None, []
    best = ranking[0]
    rs = [
        r
        for r in runs
        if r["env"] == env_id
        and r["policy"] == algo
        and r["seed"] in report_seeds
        and config_key(r["config"]) == config_key(best["config"])
    ]
    return best, sorted(rs, key=lambda r: r["seed"])


def _fmt(x: float | None) -> str:
    """A return or AUC to one decimal, ``diverged`` for null."""
    return "diverged" if x is None else f"{x:.1f}"


def table(args: argparse.Namespace, runs: list[dict[str, Any]]) -> list[str]:
    """The markdown: the best config per (env, algo) with its per-seed finals, then every config's mean AUC."""
    info = machine_info()
    select, report = args.seeds, args.report_seeds or args.seeds
    if report == select:
        seeds_note = (
            f"selected and reported on the same seeds {select}: **optimistic** (the best of several noisy means is "
            "biased up); pass `--report-seeds` with other seeds for an unbiased report"
        )
    else:
        seeds_note = f"selected on seeds {select}, reported on the other seeds {report}"
    lines = [
        "# DPG paper 5.2: COPDAC-Q vs A2C on the same tile-coded linear features",
        "",
        f"- command (last): `{info['command']}`; date: {info['date']}; machine: {info['cpu_model']}, "
        f"{info['cpu_count']} cores",
        f"- {args.timesteps} steps per run; tile coding {FEATURES['features_extractor_kwargs']}; rewards normalised "
        f"(VecNormalize, eval on raw rewards); COPDAC-Q: DPG LinearPolicy, incremental, Gaussian behaviour noise "
        f"(noise_std = fraction of the half-range); A2C {A2C_KWARGS}, linear actor and critic, std = half the range; "
        f"deterministic eval every {args.eval_freq} steps, {args.eval_episodes} episodes; AUC = time-averaged eval return",
        "- **selection rule**: per (env, algorithm), the step-size config with the best mean AUC across the selection "
        "seeds, among configs run on all of them; a config with a diverged seed (DivergenceError) ranks last",
        f"- {seeds_note}",
        "",
        "| env | algorithm | best config | seeds | final return median (min-max) | per-seed final | mean AUC |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_id in args.envs:
        for algo in args.algos:
            best, rs = best_runs(runs, env_id, algo, select, report)
            if best is None:
                continue
            finals = [r["final_return"] for r in rs]
            ok = [f for f in finals if f is not None]
            summary = f"{statistics.median(ok):.1f} ({min(ok):.1f} to {max(ok):.1f})" if ok else "-"
            mean_auc = _fmt(statistics.mean(r["auc"] for r in rs)) if rs and len(ok) == len(rs) else "-"
            lines.append(
                f"| {env_id} | {algo} | {config_label(best['config'])} | {[r['seed'] for r in rs]} | {summary} | "
                f"{', '.join(_fmt(f) for f in finals)} | {mean_auc} |"
            )
    lines += [
        "",
        f"Every config (mean AUC on the selection seeds {select}, best first):",
        "",
        "| env | algorithm | config | seeds | diverged seeds | mean AUC |",
        "|---|---|---|---|---|---|",
    ]
    for env_id in args.envs:
        for algo in args.algos:
            for row in rank_configs(runs, env_id, algo, select):
                mean_auc = "diverged" if row["n_diverged"] else f"{row['auc_mean']:.1f}"
                lines.append(
                    f"| {env_id} | {algo} | {config_label(row['config'])} | {row['seeds']} | {row['n_diverged']} | "
                    f"{mean_auc} |"
                )
    return lines


def run_jobs(jobs: list[Job], jsonl: Path, workers: int) -> None:
    """Run ``jobs`` in ``workers`` processes, appending each record to ``jsonl`` as it finishes."""
    print(f"{len(jobs)} jobs to run", flush=True)
    if not jobs:
        return
    with ProcessPoolExecutor(workers) as pool:
        for future in as_completed([pool.submit(run_job, *job) for job in jobs]):
            record = future.result()
            append_record(jsonl, record)
            print(
                f"{record['policy']} {record['env']} {config_label(record['config'])} seed {record['seed']}: "
                f"final {_fmt(record['final_return'])}, {record['wall_s']:.0f} s",
                flush=True,
            )


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line flags (``argv`` defaults to ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["MountainCarContinuous-v0", "Pendulum-v1", "sb3_pfpn/PuddleWorld-v0"])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--seeds", "--select-seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], help="grid seeds")
    parser.add_argument("--report-seeds", nargs="+", type=int, help="rerun the best config on these and report them")
    parser.add_argument("--alpha-theta", nargs="+", type=float, default=[DEFAULT_CONFIG["copdac_q"]["alpha_theta"]])
    parser.add_argument("--alpha-w", nargs="+", type=float, default=[DEFAULT_CONFIG["copdac_q"]["alpha_w"]])
    parser.add_argument("--alpha-v", nargs="+", type=float, help="COPDAC-Q baseline step sizes (default: = alpha_w)")
    parser.add_argument(
        "--noise-std",
        nargs="+",
        type=float,
        default=[DEFAULT_CONFIG["copdac_q"]["noise_std"]],
        help="COPDAC-Q behaviour noise std, as a fraction of the half-range",
    )
    parser.add_argument("--a2c-lr", nargs="+", type=float, default=[DEFAULT_CONFIG["a2c"]["learning_rate"]])
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--eval-freq", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out-dir", default="benchmarks/results")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Run the missing grid jobs (then the best configs on ``--report-seeds``), rebuild the table and the plots."""
    args = parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jsonl = out / "dpg_tasks.jsonl"
    protocol = (args.timesteps, args.eval_freq, args.eval_episodes)

    def missing(jobs: list[Job]) -> list[Job]:
        done = {record_key(r) for r in load_records(jsonl)}
        return [job for job in jobs if job_key(*job) not in done]

    cells = [(a, e) for e in args.envs for a in args.algos]
    run_jobs(
        missing([(a, e, c, s, *protocol) for a, e in cells for c in grid(a, args) for s in args.seeds]), jsonl, args.workers
    )

    def current() -> list[dict[str, Any]]:
        return [r for r in load_records(jsonl) if (r["timesteps"], r["eval_freq"], r["eval_episodes"]) == protocol]

    report = args.report_seeds or args.seeds
    if args.report_seeds:
        runs = current()
        best = [(a, e, best_runs(runs, e, a, args.seeds, report)[0]) for a, e in cells]
        jobs = [(a, e, b["config"], s, *protocol) for a, e, b in best if b is not None for s in report]
        run_jobs(missing(jobs), jsonl, args.workers)
    runs = current()
    for env_id in args.envs:
        shown, labels = [], []
        for algo in args.algos:
            best, rs = best_runs(runs, env_id, algo, args.seeds, report)
            if best is not None:
                labels.append(f"{algo} {config_label(best['config'])}")
                shown += [dict(r, policy=labels[-1]) for r in rs if not r["diverged"]]
        plot(out / f"dpg_tasks_{env_id.replace('/', '_')}.png", "COPDAC-Q vs A2C", env_id, shown, labels)
    lines = table(args, runs)
    (out / "dpg_tasks.md").write_text("\n".join([*lines, ""]), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
