"""``python -m sb3_pfpn.benchmark``: ``run`` a grid, list its ``jobs``, run one ``job``, ``report``.

Examples::

    # the quick tier (docs/guide/benchmark.md, 'The tiers'), two jobs at a time, then the table and the curves
    python -m sb3_pfpn.benchmark run --algos ppo --policies gaussian discrete pfpn \\
        --envs HalfCheetahBulletEnv-v0 ReacherBulletEnv-v0 --seeds 0 1 2 --timesteps 300000 \\
        --results benchmarks/results/quick_tier/quick_tier.jsonl --workers 2
    # the same grid as one command line per job, for a cluster scheduler
    python -m sb3_pfpn.benchmark jobs --algos ppo --policies gaussian pfpn --envs AntBulletEnv-v0 \\
        --seeds 0 1 2 3 4 --timesteps 1000000 --results shared/full.jsonl
    # only the aggregation
    python -m sb3_pfpn.benchmark report --results benchmarks/results/quick_tier/quick_tier.jsonl
    # the full tier from its grid file, on the Ray cluster this machine belongs to (ray start)
    python -m sb3_pfpn.benchmark run --grid benchmarks/grids/full.yml --engine ray --address auto
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from sb3_pfpn.benchmark.grid import ALGO_SETTINGS, POLICY_FAMILIES, PROTOCOLS, Job

#: The grid options' defaults (a ``--grid`` file replaces them; an option given as well overrides the file).
GRID_DEFAULTS: dict[str, Any] = {
    "algos": ["ppo"],
    "policies": ["gaussian", "discrete", "pfpn"],
    "seeds": [0, 1, 2],
    "timesteps": 300_000,
    "eval_freq": 20_000,
    "eval_episodes": 10,
    "n_particles": 10,
    "n_bins": 11,
    "eval_stochastic": False,
    "protocol": "benchmark",
}


def _add_job_options(parser: argparse.ArgumentParser, grid: bool = False) -> None:
    """The options of one job; with ``grid``, defaults are None (filled from the grid file or :data:`GRID_DEFAULTS`)."""

    def default(name: str) -> Any:
        return None if grid else GRID_DEFAULTS[name]

    parser.add_argument(
        "--timesteps", type=int, default=default("timesteps"), help="training env steps per job (default 300000)"
    )
    parser.add_argument(
        "--eval-freq", type=int, default=default("eval_freq"), help="env steps between evaluations (default 20000)"
    )
    parser.add_argument(
        "--eval-episodes", type=int, default=default("eval_episodes"), help="episodes per evaluation (default 10)"
    )
    parser.add_argument(
        "--n-particles", type=int, default=default("n_particles"), help="PFPN particles per action dimension (default 10)"
    )
    parser.add_argument(
        "--n-bins", type=int, default=default("n_bins"), help="DISCRETE bins per action dimension (default 11)"
    )
    parser.add_argument(
        "--eval-stochastic",
        action="store_true",
        default=default("eval_stochastic"),
        help="also evaluate the stochastic policy at every eval point",
    )
    parser.add_argument(
        "--protocol",
        choices=sorted(PROTOCOLS),
        default=default("protocol"),
        help="'benchmark' (default: 8 PPO envs, VecNormalize) or 'paper' (the reference's: 1 env, no normalisation)",
    )
    parser.add_argument("--results", required=not grid, default=None, help="JSONL results file (appended to)")
    parser.add_argument("--save-dir", default=None, help="save every final model (and VecNormalize) under this folder")
    parser.add_argument("--tensorboard", default=None, help="TensorBoard log folder")
    parser.add_argument(
        "--checkpoint-dir",
        default=None,
        help="resumable runs: a checkpoint per job under this folder every --checkpoint-freq steps; "
        "a job started again continues from its checkpoint",
    )
    parser.add_argument("--checkpoint-freq", type=int, default=100_000, help="env steps between checkpoints (default 100000)")


def _add_grid_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--grid", default=None, help="grid YAML file (benchmarks/grids/*.yml); options given as well override it"
    )
    parser.add_argument("--algos", nargs="+", default=None, choices=sorted(ALGO_SETTINGS), help="algorithms (default ppo)")
    parser.add_argument(
        "--policies", nargs="+", default=None, choices=sorted(POLICY_FAMILIES), help="policy families (default all three)"
    )
    parser.add_argument("--envs", nargs="+", default=None, help="gymnasium env ids (required without --grid)")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds (default 0 1 2)")
    _add_job_options(parser, grid=True)


def _grid(args: argparse.Namespace) -> list[Job]:
    """The grid's jobs, from ``--grid`` and the options; everything is checked before any job starts.

    Fills ``args.results`` from the grid file when it was not given.
    """
    from sb3_pfpn.benchmark.gridfile import GridError, check_grid, load_grid

    fields = (
        "algos",
        "policies",
        "envs",
        "seeds",
        "timesteps",
        "eval_freq",
        "eval_episodes",
        "n_particles",
        "n_bins",
        "eval_stochastic",
        "protocol",
        "variants",
    )
    try:
        data: dict[str, Any] = dict(GRID_DEFAULTS)
        if args.grid:
            spec = load_grid(args.grid)
            data.update({k: getattr(spec, k) for k in fields})
            args.results = args.results or spec.results
        elif args.envs is None:
            raise GridError("give --envs (or a --grid file)")
        if args.results is None:
            raise GridError(f"{args.grid} names no results file; pass --results")
        data.update({k: getattr(args, k) for k in fields if getattr(args, k, None) is not None})
        if isinstance(data["timesteps"], dict):  # --algos and --envs pick from the file's budgets
            data["timesteps"] = {
                a: {e: n for e, n in steps.items() if e in data["envs"]} if isinstance(steps, dict) else steps
                for a, steps in data["timesteps"].items()
                if a in data["algos"]
            }
        return check_grid(data, args.grid or "the command line").jobs()
    except GridError as error:
        raise SystemExit(f"python -m sb3_pfpn.benchmark: error: {error}") from None


def _job_fields(args: argparse.Namespace) -> dict[str, int]:
    """The :class:`Job` fields shared by the grid and the single-job command."""
    return {k: getattr(args, k) for k in ("eval_freq", "eval_episodes", "n_particles", "n_bins")}


def _report(results: str, out_dir: str | None, command: str | None) -> None:
    import importlib

    from sb3_pfpn.benchmark.records import results_stem
    from sb3_pfpn.benchmark.report import plot_curves, write_report
    from sb3_pfpn.benchmark.run import load_records

    missing = []
    for module in ("rliable", "matplotlib"):
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise SystemExit(
            f"python -m sb3_pfpn.benchmark: every record is in {results}, but the report needs "
            f"{' and '.join(missing)}: pip install 'sb3-pfpn[bench]', then "
            f"python -m sb3_pfpn.benchmark report --results {results}"
        )

    records = load_records(results)
    if not records:
        raise SystemExit(f"{results} has no results yet")
    stem = results_stem(results)
    folder = Path(out_dir) if out_dir else stem.parent
    table = folder / f"{stem.name}.md"
    write_report(records, table, f"Benchmark: {stem.name}", command)
    pngs = plot_curves(records, folder, prefix=stem.name)
    print(table.read_text(encoding="utf-8"))
    print("curves:", ", ".join(str(p) for p in pngs))


def _stop_on_sigterm() -> None:
    """Make SIGTERM (a scheduler stopping the driver) stop a run as Ctrl-C does: jobs in flight are
    terminated or cancelled, an embedded Ray instance is shut down, the results file stays valid."""

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread
        signal.signal(signal.SIGTERM, stop)


def main(argv: list[str] | None = None) -> None:
    """Parse the sub-command and run it."""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_pfpn.benchmark", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run every job of the grid not yet in the results file, then report")
    _add_grid_options(run)
    run.add_argument(
        "--workers", type=int, default=None, help="jobs at a time (default: 2 locally, the cluster's capacity on Ray)"
    )
    run.add_argument("--engine", choices=["local", "ray"], default="local", help="local processes (default) or Ray tasks")
    run.add_argument(
        "--address",
        default=None,
        help="Ray: empty starts a local instance; 'auto' joins the cluster of `ray start`; ray://host:10001 (Ray Client)",
    )
    run.add_argument("--cpus-per-job", type=float, default=1, help="CPUs per job (Ray's num_cpus; torch threads)")
    run.add_argument("--gpus-per-job", type=float, default=0, help="GPUs per job (Ray's num_gpus; > 0 trains on cuda)")
    run.add_argument("--retries", type=int, default=0, help="further attempts of a job that failed")
    run.add_argument("--runtime-env", default=None, help='Ray runtime_env as JSON, e.g. \'{"pip": ["sb3-pfpn[bench]"]}\'')
    run.add_argument("--no-progress", action="store_true", help="no progress bar (one line per job is still printed)")
    run.add_argument("--out-dir", default=None, help="folder for the table and PNGs (default: next to --results)")
    run.add_argument(
        "--no-report",
        action="store_true",
        help="skip the table and PNGs at the end (for a results file whose report another tool writes, "
        "e.g. python -m sb3_pfpn.experiments.pfpn_claims ablation_report)",
    )
    jobs = sub.add_parser("jobs", help="print one command line per job of the grid not yet in the results file")
    _add_grid_options(jobs)
    job = sub.add_parser("job", help="run one job and append its record (skipped if already there)")
    job.add_argument("--algo", required=True, choices=sorted(ALGO_SETTINGS), help="algorithm")
    job.add_argument("--policy", required=True, choices=sorted(POLICY_FAMILIES), help="policy family")
    job.add_argument("--env", required=True, help="gymnasium env id")
    job.add_argument("--seed", type=int, default=0, help="training seed")
    job.add_argument("--threads", type=int, default=1, help="torch threads")
    job.add_argument("--device", default="cpu", help="torch device")
    job.add_argument(
        "--record-out",
        default=None,
        help="write the record to this JSON file instead of appending it to --results (how the local engine's driver "
        "collects it)",
    )
    job.add_argument(
        "--policy-kwargs", type=json.loads, default={}, help="further policy kwargs as JSON, e.g. '{\"logits_gain\": 1.0}'"
    )
    job.add_argument(
        "--hyperparams",
        type=json.loads,
        default={},
        help="algorithm hyperparameters over the settings, e.g. '{\"ent_coef\": 0.01}'",
    )
    _add_job_options(job)
    report = sub.add_parser("report", help="rebuild the rliable table and the PNG curves from a results file")
    report.add_argument("--results", required=True, help="JSONL results file")
    report.add_argument("--out-dir", default=None, help="folder for the table and PNGs (default: next to --results)")
    args = parser.parse_args(argv)
    command = shlex.join(["python", "-m", "sb3_pfpn.benchmark", *(sys.argv[1:] if argv is None else argv)])

    from sb3_pfpn.benchmark.run import append_record, load_records, run_job, run_jobs

    if args.command == "report":
        _report(args.results, args.out_dir, None)
    elif args.command == "jobs":
        grid = _grid(args)
        done = {r.get("key") for r in load_records(args.results)}
        for j in grid:
            if j.key not in done:
                print(
                    j.shell(
                        args.results,
                        save_dir=args.save_dir,
                        tensorboard=args.tensorboard,
                        checkpoint_dir=args.checkpoint_dir,
                        checkpoint_freq=None if args.checkpoint_dir is None else str(args.checkpoint_freq),
                    )
                )
    elif args.command == "job":
        j = Job(
            args.algo,
            args.policy,
            args.env,
            args.seed,
            args.timesteps,
            **_job_fields(args),
            policy_kwargs=args.policy_kwargs,
            hyperparams=args.hyperparams,
            eval_stochastic=args.eval_stochastic,
            protocol=args.protocol,
        )
        from sb3_pfpn.benchmark.engines import lock_key, watch_driver

        watch_driver()  # started by the local engine: exit when its driver dies
        lock = lock_key(args.results, j.key)  # a second process for this key waits until this one ends
        if j.key in {r.get("key") for r in load_records(args.results)}:
            print(f"{j.key} is already in {args.results}; skipped")
            return
        record = run_job(
            j,
            save_dir=args.save_dir,
            tensorboard_log=args.tensorboard,
            threads=args.threads,
            device=args.device,
            checkpoint_dir=args.checkpoint_dir,
            checkpoint_freq=args.checkpoint_freq,
        )
        if args.record_out:  # the driver appends it
            out = Path(args.record_out)
            out.with_suffix(".tmp").write_text(json.dumps(record), encoding="utf-8")
            os.replace(out.with_suffix(".tmp"), out)
        else:
            append_record(args.results, record)
        lock.close()
        print(f"{j.key}: final {record['final_return']:.1f}, AUC {record['auc']:.1f}, {record['wall_s']:.0f} s")
    else:
        if args.engine == "ray":
            from sb3_pfpn.benchmark.engines import import_ray

            try:
                import_ray()
            except ImportError as error:
                raise SystemExit(f"python -m sb3_pfpn.benchmark: error: {error}") from None
        try:
            runtime_env = json.loads(args.runtime_env) if args.runtime_env else None
        except json.JSONDecodeError as error:
            raise SystemExit(f"python -m sb3_pfpn.benchmark: error: --runtime-env is not valid JSON: {error}") from None
        grid = _grid(args)
        _stop_on_sigterm()
        failed = run_jobs(
            grid,
            args.results,
            args.workers,
            save_dir=args.save_dir,
            tensorboard_log=args.tensorboard,
            checkpoint_dir=args.checkpoint_dir,
            checkpoint_freq=args.checkpoint_freq,
            engine=args.engine,
            address=args.address,
            cpus_per_job=args.cpus_per_job,
            gpus_per_job=args.gpus_per_job,
            retries=args.retries,
            runtime_env=runtime_env,
            progress=False if args.no_progress else None,
        )
        if not args.no_report:
            _report(args.results, args.out_dir, command)
        if failed:
            from sb3_pfpn.benchmark.engines import failures_path

            raise SystemExit(f"{len(failed)} job(s) failed: {', '.join(failed)} (errors: {failures_path(args.results)})")


if __name__ == "__main__":
    main()
