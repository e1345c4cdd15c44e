"""Report of a PFPN ablation grid: the runner's rliable table and curves, deterministic vs stochastic
returns, and PPO's per-update diagnostics (tables and one figure per env).

Example (the quick-tier ablation of docs/results.md)::

    python scripts/ablation_report.py --results benchmarks/results/ablations/ablation_quick.jsonl
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from sb3_pfpn.benchmark.report import plot_curves, write_report
from sb3_pfpn.benchmark.run import load_records
from sb3_pfpn.experiments.pfpn_claims.ablation_report import diagnostics_table, plot_diagnostics, returns_table


def main() -> None:
    """Parse the flags and write ``<stem>.md`` (with both extra tables) and the PNGs next to the results."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", required=True, help="JSONL records of scripts/run_ablation.py --eval-stochastic")
    parser.add_argument("--out-dir", default=None, help="folder for the tables and PNGs (default: next to --results)")
    parser.add_argument(
        "--at", type=int, nargs="+", default=[50_000, 150_000, 300_000], help="budgets of the diagnostics table"
    )
    parser.add_argument("--window", type=int, default=20_000, help="env steps of updates averaged at each budget")
    parser.add_argument("--title", default="PFPN ablation", help="the table's title")
    args = parser.parse_args()
    results = Path(args.results)
    out = Path(args.out_dir) if args.out_dir else results.parent
    records = load_records(results)
    if not records:
        raise SystemExit(f"{results} holds no records")
    table = out / f"{results.stem}.md"
    write_report(records, table, f"{args.title}: {results.stem}", shlex.join(["python", *sys.argv]))
    plot_curves(records, out, prefix=results.stem)
    plot_diagnostics(records, out, prefix=f"{results.stem}_diagnostics")
    extra = [
        "## Deterministic and stochastic evaluation",
        "",
        "IQM across seeds [95% bootstrap CI] of the last evaluation and of the time-averaged return, "
        "the same eval env and episodes for both policies.",
        "",
        returns_table(records),
        "## What PPO saw",
        "",
        f"Median over seeds of each quantity averaged over the updates of the {args.window // 1000}k steps up to "
        "each budget (SB3's `train/*` values; weight entropy per action dimension is log(n) for uniform weights).",
        "",
        diagnostics_table(records, at=tuple(args.at), window=args.window),
    ]
    with table.open("a", encoding="utf-8") as f:
        f.write("\n".join(extra))
    print(table.read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
