"""Pool several :mod:`.throughput` runs of one protocol: the paired ratios' median and a 95% interval.

A thin command line over :func:`sb3_pfpn.experiments.cost.throughput.pool_runs`: every round of every run gives one
paired ratio (PFPN's steps/s over the Gaussian's in the same round); the interval is a bootstrap
that draws whole runs. With ``--target`` it says whether the interval clears it. ``scripts/pool_throughput.py`` runs it too.

Example::

    python -m sb3_pfpn.experiments.cost pool RUN1.json RUN2.json RUN3.json --target 0.93  # JSON files of throughput
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sb3_pfpn.benchmark.records import command_line
from sb3_pfpn.experiments.cost.throughput import pool_runs, pooled_markdown

__all__ = ["main", "parse_args"]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line flags."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("files", nargs="+", type=Path, help="JSON files written by bench_throughput.py")
    parser.add_argument("--config", default="pfpn10", help="the PFPN config to compare with the Gaussian")
    parser.add_argument("--target", type=float, default=None, help="a ratio to judge the pooled interval against")
    parser.add_argument("--n-boot", type=int, default=10_000, help="bootstrap resamples")
    parser.add_argument("--out", type=Path, default=None, help="also write the table to this markdown file")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Pool the files and print the table."""
    args = parse_args(argv)
    documents = []
    for path in args.files:
        try:
            documents.append((path.stem, json.loads(path.read_text(encoding="utf-8"))))
        except (OSError, json.JSONDecodeError) as err:
            raise SystemExit(f"{path}: not a readable bench_throughput JSON file ({err})") from err
    try:
        pooled = pool_runs(documents, config=args.config, target=args.target, n_boot=args.n_boot)
    except ValueError as err:  # files that do not pool: the message names the file and the fix
        raise SystemExit(str(err)) from err
    table = pooled_markdown(pooled, command=command_line())
    print(table)
    if args.out is not None:
        args.out.write_text(table, encoding="utf-8")


if __name__ == "__main__":
    main()
