"""Compare benchmark runs at equal steps, across results files and budgets (read off the eval curves).

``scripts/compare_at_steps.py`` runs it too.

Example (the quick tier's PFPN runs against the 300k-step ablation, at 160k steps)::

    python -m sb3_pfpn.experiments.pfpn_claims compare_at_steps --steps 160000 \\
        --results benchmarks/results/quick_tier/quick_tier.jsonl \\
        benchmarks/results/ablations/ablation_quick.jsonl.gz --labels pfpn10 "pfpn10[logits_gain=1.0]" --seeds 0 1 2
"""

from __future__ import annotations

import argparse

from sb3_pfpn.benchmark.report import compare_at_steps, display_label
from sb3_pfpn.benchmark.run import load_records

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    """Parse the flags and print the markdown table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, required=True, help="env steps to compare at")
    parser.add_argument("--results", nargs="+", required=True, help="JSONL results files")
    parser.add_argument("--labels", nargs="*", default=None, help="keep only these policy labels")
    parser.add_argument("--envs", nargs="*", default=None, help="keep only these env ids")
    parser.add_argument("--seeds", nargs="*", type=int, default=None, help="keep only these seeds")
    args = parser.parse_args(argv)
    records = [r for path in args.results for r in load_records(path)]
    records = [
        r
        for r in records
        if (args.labels is None or display_label(r) in args.labels)
        and (args.envs is None or r["job"]["env_id"] in args.envs)
        and (args.seeds is None or r["job"]["seed"] in args.seeds)
    ]
    print(compare_at_steps(records, args.steps), end="")


if __name__ == "__main__":
    main()
