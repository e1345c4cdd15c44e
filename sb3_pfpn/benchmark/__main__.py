"""``python -m sb3_pfpn.benchmark``: ``run`` a grid, list its ``jobs``, run one ``job``, ``report``.

Examples::

    # the quick tier (BENCHMARKS.md §2), two jobs at a time, then the table and the curves
    python -m sb3_pfpn.benchmark run --algos ppo --policies gaussian discrete pfpn \\
        --envs HalfCheetahBulletEnv-v0 ReacherBulletEnv-v0 --seeds 0 1 2 --timesteps 300000 \\
        --results benchmarks/results/quick_tier.jsonl --workers 2
    # the same grid as one command line per job, for a cluster scheduler
    python -m sb3_pfpn.benchmark jobs --algos ppo --policies gaussian pfpn --envs AntBulletEnv-v0 \\
        --seeds 0 1 2 3 4 --timesteps 1000000 --results shared/full.jsonl
    # only the aggregation
    python -m sb3_pfpn.benchmark report --results benchmarks/results/quick_tier.jsonl
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from sb3_pfpn.benchmark.grid import ALGO_SETTINGS, POLICY_FAMILIES, Job, expand_grid


def _add_job_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--timesteps", type=int, default=300_000, help="training env steps per job")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    parser.add_argument("--n-particles", type=int, default=10, help="PFPN particles per action dimension")
    parser.add_argument("--n-bins", type=int, default=11, help="DISCRETE bins per action dimension")
    parser.add_argument("--results", required=True, help="JSONL results file (appended to)")
    parser.add_argument("--save-dir", default=None, help="save every final model (and VecNormalize) under this folder")
    parser.add_argument("--tensorboard", default=None, help="TensorBoard log folder")


def _add_grid_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--algos", nargs="+", default=["ppo"], choices=sorted(ALGO_SETTINGS), help="algorithms")
    parser.add_argument(
        "--policies",
        nargs="+",
        default=["gaussian", "discrete", "pfpn"],
        choices=sorted(POLICY_FAMILIES),
        help="policy families",
    )
    parser.add_argument("--envs", nargs="+", required=True, help="gymnasium env ids")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds")
    _add_job_options(parser)


def _grid(args: argparse.Namespace) -> list[Job]:
    """The grid's jobs; every env id is checked first, so a typo fails before any job starts."""
    from sb3_pfpn.benchmark.run import check_env_id

    for env_id in args.envs:
        try:
            check_env_id(env_id)
        except ValueError as error:
            raise SystemExit(f"python -m sb3_pfpn.benchmark: error: {error}") from None
    return expand_grid(args.algos, args.policies, args.envs, args.seeds, args.timesteps, **_job_fields(args))


def _job_fields(args: argparse.Namespace) -> dict[str, int]:
    """The :class:`Job` fields shared by the grid and the single-job command."""
    return {k: getattr(args, k) for k in ("eval_freq", "eval_episodes", "n_particles", "n_bins")}


def _report(results: str, out_dir: str | None, command: str | None) -> None:
    from sb3_pfpn.benchmark.report import plot_curves, write_report
    from sb3_pfpn.benchmark.run import load_records

    records = load_records(results)
    if not records:
        raise SystemExit(f"{results} has no results yet")
    stem = Path(results).with_suffix("")
    folder = Path(out_dir) if out_dir else stem.parent
    table = folder / f"{stem.name}.md"
    write_report(records, table, f"Benchmark: {stem.name}", command)
    pngs = plot_curves(records, folder, prefix=stem.name)
    print(table.read_text(encoding="utf-8"))
    print("curves:", ", ".join(str(p) for p in pngs))


def main(argv: list[str] | None = None) -> None:
    """Parse the sub-command and run it."""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_pfpn.benchmark", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run every job of the grid not yet in the results file, then report")
    _add_grid_options(run)
    run.add_argument("--workers", type=int, default=2, help="parallel job processes")
    run.add_argument("--out-dir", default=None, help="folder for the table and PNGs (default: next to --results)")
    jobs = sub.add_parser("jobs", help="print one command line per job of the grid not yet in the results file")
    _add_grid_options(jobs)
    job = sub.add_parser("job", help="run one job and append its record (skipped if already there)")
    job.add_argument("--algo", required=True, choices=sorted(ALGO_SETTINGS), help="algorithm")
    job.add_argument("--policy", required=True, choices=sorted(POLICY_FAMILIES), help="policy family")
    job.add_argument("--env", required=True, help="gymnasium env id")
    job.add_argument("--seed", type=int, default=0, help="training seed")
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
        done = {r.get("key") for r in load_records(args.results)}
        for j in _grid(args):
            if j.key not in done:
                print(j.shell(args.results, save_dir=args.save_dir, tensorboard=args.tensorboard))
    elif args.command == "job":
        j = Job(args.algo, args.policy, args.env, args.seed, args.timesteps, **_job_fields(args))
        if j.key in {r.get("key") for r in load_records(args.results)}:
            print(f"{j.key} is already in {args.results}; skipped")
            return
        record = run_job(j, save_dir=args.save_dir, tensorboard_log=args.tensorboard)
        append_record(args.results, record)
        print(f"{j.key}: final {record['final_return']:.1f}, AUC {record['auc']:.1f}, {record['wall_s']:.0f} s")
    else:
        failed = run_jobs(_grid(args), args.results, args.workers, save_dir=args.save_dir, tensorboard_log=args.tensorboard)
        _report(args.results, args.out_dir, command)
        if failed:
            raise SystemExit(f"{len(failed)} job(s) failed: {', '.join(failed)}")


if __name__ == "__main__":
    main()
