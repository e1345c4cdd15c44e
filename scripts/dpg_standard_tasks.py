"""DPG paper, section 5.2, by its protocol: COPDAC-Q vs SAC vs OffPAC on the same tile-coded features.

The learners and the protocol live in :mod:`sb3_pfpn.experiments.dpg_paper.standard_tasks` and
:mod:`sb3_pfpn.experiments.dpg_paper.learners`. Phase 1 runs every config of each method's grid on the
``--select-seeds``; phase 2 reruns each (env, method)'s best config (mean AUC of the test curve)
on the ``--report-seeds``. Every finished run is appended to ``<out>/<name>.jsonl`` (a rerun skips
jobs already there); ``<name>.md`` and one ``<name>_<env>.png`` per task (mean test return of the
report seeds with a 95% confidence band, like the paper's Figure 2) are rebuilt from the records.

Example (the committed, reduced run)::

    python scripts/dpg_standard_tasks.py --steps 30000 --eval-every 5000 --eval-episodes 1 \\
        --select-seeds 100 101 --report-seeds 0 1 2 3 4 5 6 7 8 9 --methods copdac_q sac offpac
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from sb3_pfpn.benchmark.run import append_record, load_records, machine_info
from sb3_pfpn.experiments.dpg_paper.standard_tasks import (
    ENVS,
    GAMMA,
    TILES,
    best_config,
    default_grid,
    run_job,
    summary_rows,
    zero_action_return,
)

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def job_key(method: str, env_id: str, config: dict[str, float], seed: int, args: argparse.Namespace) -> str:
    """What makes two runs the same job."""
    return json.dumps(
        [method, env_id, sorted(config.items()), seed, args.steps, args.eval_every, args.eval_episodes, args.max_episode_steps]
    )


def report(args: argparse.Namespace, runs: list[dict[str, Any]]) -> list[str]:
    """The markdown table and the figures."""
    info = machine_info()
    rows = summary_rows(runs, args.envs, args.methods, args.select_seeds, args.report_seeds)
    lines = [
        "# DPG paper 5.2 by its protocol: COPDAC-Q vs SAC vs OffPAC (incremental, linear, tile coding)"
        if args.max_episode_steps == 5000
        else f"# DPG's linear learners on the 5.2 machinery with {args.max_episode_steps}-step episodes "
        "(not the paper's protocol: it cuts episodes at 5000 steps)",
        "",
        "`copdac_q` is the paper's unbounded linear actor; `copdac_q_bounded` (a deviation) squashes it into the "
        'action box, the twin of `DPG("LinearPolicy", policy_kwargs=dict(bounded_actor=True))`.',
        "",
        f"- command: `{info['command']}`; date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores",
        f"- {args.steps} training steps per run; episodes cut at {args.max_episode_steps} steps (training and tests); "
        "gamma 0.99 "
        f"({GAMMA}); tile coding {TILES} per task (features sum to 1); test = capped mean action, "
        f"{args.eval_episodes} episode(s) every {args.eval_every} steps; AUC = mean test return over the curve",
        f"- step sizes selected on seeds {args.select_seeds} (best mean AUC; a diverged seed ranks a config last), "
        f"reported on seeds {args.report_seeds}",
        "",
        "| task | method | selected config | report seeds | final test return, mean (95% CI) | mean AUC | final test "
        "reached a terminal state (goal) |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_id in args.envs:
        zero = zero_action_return(env_id, args.report_seeds, args.max_episode_steps)
        lines.append(f"| {env_id} | zero action (reference) | - | {len(args.report_seeds)} | {zero:.1f} | - | - |")
    for row in rows:
        rs = row["runs"]
        label = " ".join(f"{k}={v}" if isinstance(v, bool) else f"{k}={v:g}" for k, v in row["config"].items())
        finals = [r["final_return"] for r in rs if not r["diverged"]]
        n_div = sum(r["diverged"] for r in rs)
        if len(finals) >= 2:
            half = 1.96 * statistics.stdev(finals) / np.sqrt(len(finals))
            final = f"{statistics.mean(finals):.1f} (+-{half:.1f})"
        else:
            final = "-"
        aucs = [r["auc"] for r in rs if not r["diverged"]]
        mean_auc = f"{statistics.mean(aucs):.1f}" if aucs else "-"
        goal = sum(r.get("final_terminated", 0.0) > 0 for r in rs)
        lines.append(
            f"| {row['env']} | {row['method']} | {label} | {len(rs)}{f' ({n_div} diverged)' if n_div else ''} "
            f"| {final} | {mean_auc} | {goal} of {len(rs)} |"
        )
    lines += ["", "Every config on the selection seeds (mean AUC, best first):", "", "| task | method | config | mean AUC |"]
    lines.append("|---|---|---|---|")
    for env_id in args.envs:
        for method in args.methods:
            by: dict[str, list[dict[str, Any]]] = {}
            for r in runs:
                if r["env"] == env_id and r["method"] == method and r["seed"] in args.select_seeds:
                    by.setdefault(json.dumps(sorted(r["config"].items())), []).append(r)
            scored = [
                (statistics.mean(r["auc"] for r in rs) if all(not r["diverged"] for r in rs) else -np.inf, rs[0]["config"])
                for rs in by.values()
            ]
            for score, config in sorted(scored, key=lambda x: -x[0]):
                label = " ".join(f"{k}={v}" if isinstance(v, bool) else f"{k}={v:g}" for k, v in config.items())
                lines.append(f"| {env_id} | {method} | {label} | {score:.1f} |")
    for env_id in args.envs:
        fig, ax = plt.subplots(figsize=(5.5, 4), dpi=110)
        for row in (r for r in rows if r["env"] == env_id):
            rs = [r for r in row["runs"] if not r["diverged"]]
            if not rs:
                continue
            x = np.array([p[0] for p in rs[0]["curve"]])
            ys = np.array([[p[1] for p in r["curve"]] for r in rs])
            mean = ys.mean(0)
            half = 1.96 * ys.std(0, ddof=1) / np.sqrt(len(rs)) if len(rs) > 1 else np.zeros_like(mean)
            (line,) = ax.plot(x, mean, label=f"{row['method']} ({len(rs)} runs)")
            ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2)
        ax.set_title(f"{env_id}: test return of the mean policy (95% CI)", fontsize=8)
        ax.set_xlabel("training steps")
        ax.set_ylabel("return per episode (<= 5000 steps)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(Path(args.out_dir) / f"{args.name}_{env_id.replace('/', '_')}.png")
        plt.close(fig)
    return lines


def main(argv: list[str] | None = None) -> None:
    """Run the missing jobs of both phases, then rebuild the table and figures."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--methods", nargs="+", default=["copdac_q", "copdac_q_bounded", "sac", "offpac"])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=1)
    parser.add_argument("--max-episode-steps", type=int, default=5000, help="episode cut (the paper: 5000)")
    parser.add_argument("--select-seeds", nargs="+", type=int, default=[100, 101])
    parser.add_argument("--report-seeds", nargs="+", type=int, default=list(range(10)))
    parser.add_argument("--grid", default=None, help="JSON {method: [config, ...]} replacing the default grid")
    parser.add_argument("--out-dir", default="benchmarks/results/dpg_standard_tasks")
    parser.add_argument("--name", default="dpg_paper_tasks")
    parser.add_argument("--report-only", action="store_true", help="rebuild the table and figures from the records")
    args = parser.parse_args(argv)
    grid = json.loads(args.grid) if args.grid else default_grid()
    jsonl = Path(args.out_dir) / f"{args.name}.jsonl"
    runs = [
        r
        for r in (load_records(jsonl) if jsonl.exists() else [])
        if r["steps"] == args.steps and r.get("max_episode_steps", 5000) == args.max_episode_steps
    ]
    done = {job_key(r["method"], r["env"], r["config"], r["seed"], args) for r in runs if r["eval_every"] == args.eval_every}

    def run(method: str, env_id: str, config: dict[str, float], seed: int) -> None:
        if job_key(method, env_id, config, seed, args) in done:
            return
        record = run_job(method, env_id, config, seed, args.steps, args.eval_every, args.eval_episodes, args.max_episode_steps)
        record["machine"] = machine_info()
        append_record(jsonl, record)
        runs.append(record)
        print(f"{method} {env_id} {config} seed {seed}: auc {record['auc']} ({record['wall_s']:.0f}s)", flush=True)

    for env_id in args.envs if not args.report_only else []:
        for method in args.methods:
            for config in grid[method]:
                for seed in args.select_seeds:
                    run(method, env_id, config, seed)
    for env_id in args.envs if not args.report_only else []:
        for method in args.methods:
            config = best_config(runs, env_id, method, args.select_seeds)
            for seed in args.report_seeds if config else []:
                run(method, env_id, config, seed)
    lines = report(args, runs)
    (Path(args.out_dir) / f"{args.name}.md").write_text("\n".join([*lines, ""]), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
