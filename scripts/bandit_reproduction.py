"""Reproduce the DPG paper's bandit result: COPDAC-B vs SAC-B at m = 10, 25, 50 (BENCHMARKS.md §3).

For every m and method, each step size of the grid runs on every seed; the step size with the
lowest median final cost is reported. Writes ``<out>/bandit.json`` (every curve), ``bandit.md``
(table) and ``bandit.png`` (median cost of the mean action vs steps, log scale).

Example::

    python scripts/bandit_reproduction.py --dims 10 25 50 --seeds 0 1 2 3 4 --steps 20000
"""

from __future__ import annotations

import argparse
import json
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import torch as th
from bench_throughput import machine_info

from sb3_pfpn.dpg.bandit_experiment import run_copdac_b, run_sac_b

matplotlib.use("Agg")
import matplotlib.pyplot as plt

METHODS = ("COPDAC-B", "SAC-B (bias out)", "SAC-B (bias in)")


def job(method: str, m: int, seed: int, alpha: float, steps: int) -> dict[str, Any]:
    """One run (in a worker process)."""
    th.set_num_threads(1)
    if method == "COPDAC-B":
        curve = run_copdac_b(m, seed, alpha, steps)
    else:
        curve = run_sac_b(m, seed, alpha, steps, bias_in_gradient=method.endswith("in)"))
    return {"method": method, "m": m, "seed": seed, "alpha": alpha, "curve": curve}


def steps_to(curve: list[list[float]], fraction: float) -> float:
    """First step where the cost is below ``fraction`` of the initial cost (inf if never)."""
    initial = curve[0][1]
    return next((step for step, cost in curve if cost <= fraction * initial), float("inf"))


def main() -> None:
    """Run the grid, pick each cell's best step size, write the table and the plot."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dims", nargs="+", type=int, default=[10, 25, 50])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--copdac-alphas", nargs="+", type=float, default=[0.03, 0.1, 0.3, 1.0])
    parser.add_argument("--sac-alphas", nargs="+", type=float, default=[0.003, 0.01, 0.03, 0.1])
    parser.add_argument("--sac-bias-in-alphas", nargs="+", type=float, default=[1e-4, 3e-4, 1e-3, 3e-3])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out-dir", default="benchmarks/results")
    args = parser.parse_args()
    grid = [
        (meth, m, s, a)
        for m in args.dims
        for meth in METHODS
        for a in {"COPDAC-B": args.copdac_alphas, "SAC-B (bias out)": args.sac_alphas}.get(meth, args.sac_bias_in_alphas)
        for s in args.seeds
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(pool.map(job, *zip(*grid, strict=True), [args.steps] * len(grid)))
    best: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for meth in METHODS:
        for m in args.dims:
            by_alpha: dict[float, list[dict[str, Any]]] = {}
            for r in runs:
                if r["method"] == meth and r["m"] == m:
                    by_alpha.setdefault(r["alpha"], []).append(r)
            best[meth, m] = min(by_alpha.values(), key=lambda rs: statistics.median(x["curve"][-1][1] for x in rs))
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bandit.json").write_text(json.dumps({"args": vars(args), "machine": machine_info(), "runs": runs}), "utf-8")
    info = machine_info()
    lines = [
        "# The DPG paper's bandit: COPDAC-B vs SAC-B",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores; "
        f"sb3_pfpn {info['sb3_pfpn']}, torch {info['torch']}, stable-baselines3 {info['stable_baselines3']}",
        f"- {args.steps} steps per run, seeds {args.seeds} (problem seed = run seed), theta_0 = 0, behaviour / initial "
        f"std 1, a* = 4, C = rotated diag of random {{0.1, 1}}; step-size grids: COPDAC-B {args.copdac_alphas}, "
        f"SAC-B bias out {args.sac_alphas}, bias in {args.sac_bias_in_alphas} (the best median final cost is reported; "
        "inf = diverged)",
        "",
        "| m | method | best step size | steps to 1% of initial cost (median, min-max) | final cost (median, min-max) |",
        "|---|---|---|---|---|",
    ]
    for m in args.dims:
        for meth in METHODS:
            rs = best[meth, m]
            hits = [steps_to(r["curve"], 0.01) for r in rs]
            finals = [r["curve"][-1][1] for r in rs]
            lines.append(
                f"| {m} | {meth} | {rs[0]['alpha']} | {statistics.median(hits):.0f} ({min(hits):.0f}-{max(hits):.0f}) "
                f"| {statistics.median(finals):.3g} ({min(finals):.3g}-{max(finals):.3g}) |"
            )
    lines += ["", "Curves: `bandit.png`; every run: `bandit.json`.", ""]
    (out / "bandit.md").write_text("\n".join(lines), encoding="utf-8")
    fig, axes = plt.subplots(1, len(args.dims), figsize=(4.5 * len(args.dims), 3.8), dpi=110, squeeze=False)
    for ax, m in zip(axes[0], args.dims, strict=True):
        for meth in METHODS:
            rs = best[meth, m]
            x = np.array([p[0] for p in rs[0]["curve"]])
            ys = np.array([[p[1] for p in r["curve"]] for r in rs])
            (line,) = ax.plot(x, np.median(ys, axis=0), label=f"{meth} (alpha {rs[0]['alpha']})")
            ax.fill_between(x, ys.min(axis=0), ys.max(axis=0), color=line.get_color(), alpha=0.15)
        ax.set_yscale("log")
        initial = best["COPDAC-B", m][0]["curve"][0][1]
        ax.set_ylim(top=10 * initial)  # diverging runs leave the plot at the top
        ax.set_title(f"m = {m}")
        ax.set_xlabel("steps")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("cost of the mean action")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "bandit.png")
    print((out / "bandit.md").read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
