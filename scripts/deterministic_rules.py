"""Re-evaluate a grid's saved PFPN models under each deterministic rule and stochastically.

Example (the rule comparison of docs/results.md, on the quick-tier ablation's models)::

    python scripts/deterministic_rules.py --save-dir runs/ablation_quick --episodes 10 \\
        --results benchmarks/results/ablations/deterministic_rules.jsonl \\
        --table benchmarks/results/ablations/deterministic_rules.md
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shlex
import sys
from pathlib import Path

import torch as th

from sb3_pfpn.experiments.pfpn_claims.deterministic_rules import evaluate_saved_runs, rules_table


def main() -> None:
    """Parse the flags, evaluate the runs not yet in the results file, write the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--save-dir", required=True, help="the grid's --save-dir")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per rule and run")
    parser.add_argument("--results", required=True, help="JSONL file (resumable)")
    parser.add_argument("--table", default=None, help="write the markdown table here too")
    parser.add_argument("--match", default="", help="only PFPN run folders whose name also contains this")
    args = parser.parse_args()
    th.set_num_threads(1)
    records = evaluate_saved_runs(args.save_dir, args.episodes, args.results, match=args.match)
    table = rules_table(records)
    print(table)
    if args.table:
        header = (
            f"# Deterministic rules on saved PFPN runs\n\nCommand: `{shlex.join(['python', *sys.argv])}`, "
            f"{dt.date.today().isoformat()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}. "
            f"{args.episodes} episodes per rule and run, eval env seeded `seed + 10000` for every rule. "
            "`top`: the highest-weight particle's mean (reference); `mean`: the weight-averaged particle action; "
            "`density`: the particle mean of highest mixture density.\n\n"
        )
        Path(args.table).write_text(header + table + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
