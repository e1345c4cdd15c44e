"""The DPG paper's bandit (section 5.1) by its protocol: COPDAC-B vs SAC-B at m = 10, 25, 50.

Every (m, method, config, seed) is one job (the methods, configs and runs live in
:mod:`sb3_pfpn.experiments.dpg_paper.bandit`); finished jobs are appended to ``<out>/bandit.jsonl``
(cost curve subsampled to ~60 log-spaced points, and the selection metric) and a rerun skips them.
Selection: per (m, method), the config with the lowest mean over the seeds of
``log10(mean cost of theta over the last 10% of batches)`` (a diverged run counts as +inf).
Writes ``bandit.md`` (best configs, final costs, the COPDAC-B/SAC-B ratios) and ``bandit_m<m>.png``
(one figure per m, like the paper's Figure 1: cost of the mean vs steps, log scale, median and
min-max band over the seeds).

Example (the committed run)::

    python scripts/bandit_reproduction.py --dims 10 25 50 --seeds 0 1 2 3 4 --steps 20000
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import torch as th

from sb3_pfpn.benchmark.run import append_record, load_records, machine_info
from sb3_pfpn.experiments.dpg_paper.bandit import METHODS, final_log_cost, run_config, subsample, sweep_configs

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def key(method: str, m: int, seed: int, steps: int, config: dict[str, float]) -> str:
    """What makes two jobs the same."""
    return json.dumps([method, m, seed, steps, sorted(config.items())])


def best_configs(runs: list[dict[str, Any]], m: int, method: str, seeds: list[int]) -> tuple[dict[str, float], list]:
    """The best config of (m, method) over ``seeds`` and its runs."""
    by: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        if r["m"] == m and r["method"] == method and r["seed"] in seeds:
            by.setdefault(json.dumps(sorted(r["config"].items())), []).append(r)
    complete = [rs for rs in by.values() if {r["seed"] for r in rs} >= set(seeds)]

    def score(rs: list[dict[str, Any]]) -> tuple[int, float]:
        finite = [r["metric"] for r in rs if math.isfinite(r["metric"])]
        return len(rs) - len(finite), statistics.mean(finite) if finite else math.inf

    best = min(complete, key=score)
    return best[0]["config"], sorted(best, key=lambda r: r["seed"])


def main(argv: list[str] | None = None) -> None:
    """Run the missing jobs, then write the table and one plot per m."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dims", nargs="+", type=int, default=[10, 25, 50])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--alphas", nargs="+", type=float, default=[0.1, 0.3, 0.9])
    parser.add_argument("--sac-extra-alphas", nargs="+", type=float, default=[1e-3, 1e-2])
    parser.add_argument("--variances", nargs="+", type=float, default=[1e-4, 1e-2, 1.0])
    parser.add_argument("--alpha-ys", nargs="+", type=float, default=[1e-2, 1e-1])
    parser.add_argument("--out-dir", default="benchmarks/results/dpg_bandit")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    out = Path(args.out_dir)
    jsonl = out / "bandit.jsonl"
    runs = load_records(jsonl) if jsonl.exists() else []
    done = {key(r["method"], r["m"], r["seed"], r["steps"], r["config"]) for r in runs}
    grids = {}
    for meth in args.methods:
        alphas = args.alphas + ([] if meth == "COPDAC-B" else args.sac_extra_alphas)
        grids[meth] = sweep_configs(meth, alphas, args.variances, args.alpha_ys)
    for m in args.dims:
        for meth in args.methods:
            for config in grids[meth]:
                for seed in args.seeds:
                    if key(meth, m, seed, args.steps, config) in done:
                        continue
                    curve = run_config(meth, m, seed, args.steps, config)
                    record = {
                        "method": meth, "m": m, "seed": seed, "steps": args.steps, "config": config,
                        "metric": final_log_cost(curve), "final_cost": curve[-1][1], "curve": subsample(curve),
                    }  # fmt: skip
                    append_record(jsonl, record)
                    runs.append(record)
            print(f"m={m} {meth}: done", flush=True)
    runs = [r for r in runs if r["steps"] == args.steps]
    info = machine_info()
    lines = [
        "# The DPG paper's bandit (section 5.1) by its protocol: COPDAC-B vs SAC-B",
        "",
        f"- command: `{info['command']}`; date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} "
        f"cores; sb3_pfpn {info['sb3_pfpn']}, torch {info['torch']}",
        f"- {args.steps} steps per run (batches of 2m steps, one actor step per batch), seeds {args.seeds} "
        "(problem seed = run seed), theta_0 = 0, a* = 4, C = random rotation of diag of random {0.1, 1}",
        f"- grids: mean step size {args.alphas} (SAC-B also {args.sac_extra_alphas}); variance (COPDAC-B "
        f"sigma_beta^2, SAC-B initial exp(y), fixed-variance SAC-B's exp(y)) {args.variances}; SAC-B alpha_y "
        f"{args.alpha_ys}",
        "- selection: per (m, method), fewest diverged seeds, then lowest mean over the other seeds of log10(mean "
        "cost of theta over the last 10% of batches); the same seeds report (the paper: 'best parameters', 5 runs); "
        "inf = diverged",
        "",
        "| m | method | best config | diverged seeds | final cost of theta, median (min-max) | median ratio to COPDAC-B |",
        "|---|---|---|---|---|---|",
    ]
    best = {(m, meth): best_configs(runs, m, meth, args.seeds) for m in args.dims for meth in args.methods}
    for m in args.dims:
        ref = statistics.median(r["final_cost"] for r in best[m, "COPDAC-B"][1]) if "COPDAC-B" in args.methods else math.nan
        for meth in args.methods:
            config, rs = best[m, meth]
            finals = [r["final_cost"] for r in rs]
            med = statistics.median(finals)
            label = " ".join(f"{k}={v:g}" for k, v in config.items())
            n_div = sum(not math.isfinite(f) for f in finals)
            spread = f"{min(finals):.3g} to {max(finals):.3g}"
            lines.append(f"| {m} | {meth} | {label} | {n_div} | {med:.3g} ({spread}) | {med / ref:.3g} |")
    lines += ["", "Curves: `bandit_m<m>.png`; every run: `bandit.jsonl`.", ""]
    (out / "bandit.md").write_text("\n".join(lines), encoding="utf-8")
    for m in args.dims:
        fig, ax = plt.subplots(figsize=(5.5, 4), dpi=110)
        for meth in args.methods:
            config, rs = best[m, meth]
            x = np.array([p[0] for p in rs[0]["curve"]])
            ys = np.array([[p[1] for p in r["curve"]] for r in rs])
            n_div = int(np.sum(~np.isfinite(ys[:, -1])))
            (line,) = ax.plot(x, np.median(ys, axis=0), label=meth + (f" ({n_div} of {len(rs)} diverged)" if n_div else ""))
            ax.fill_between(x, ys.min(axis=0), ys.max(axis=0), color=line.get_color(), alpha=0.15)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(top=10 * best[m, args.methods[0]][1][0]["curve"][0][1])
        ax.set_title(f"bandit, m = {m}: cost of the mean action (median, min-max of {len(args.seeds)} runs)", fontsize=8)
        ax.set_xlabel("time-steps")
        ax.set_ylabel("cost")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"bandit_m{m}.png")
        plt.close(fig)
    print((out / "bandit.md").read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
