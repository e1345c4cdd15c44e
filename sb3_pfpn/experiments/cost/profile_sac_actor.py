"""Where SAC's PFPN cost is: the actor's ``action_log_prob`` alone, Gaussian vs PFPN, side by side.

A thin command line over :func:`sb3_pfpn.experiments.cost.scaling.sac_actor_call_times` (one process,
``torch.set_num_threads(1)``, minimum over ``--rounds`` rounds of 5 calls, configs alternated).
Prints a markdown table and the load average. ``scripts/profile_sac_actor.py`` runs it too.

Example::

    python -m sb3_pfpn.experiments.cost profile_sac_actor --batch 256 --particles 10 --rounds 100
"""

from __future__ import annotations

import argparse
import os

import torch as th

from sb3_pfpn.experiments.cost.scaling import sac_actor_call_times

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    """Time the actor calls of both policies and print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--obs-dim", type=int, default=26)
    parser.add_argument("--action-dim", type=int, default=6)
    parser.add_argument("--particles", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=100)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    load = os.getloadavg()[0]
    best = sac_actor_call_times(args.batch, args.obs_dim, args.action_dim, args.particles, args.rounds)
    names = list(best["grad"])
    print(f"- 1-min load average before: {load:.2f}; batch {args.batch}, m = {args.action_dim}, n = {args.particles}")
    print("")
    print(f"| call | {names[0]} µs (min) | {names[1]} µs (min) | difference µs |")
    print("|---|---|---|---|")
    for call, row in best.items():
        a, b = row[names[0]], row[names[1]]
        print(f"| {call} | {a:.0f} | {b:.0f} | {b - a:+.0f} |")


if __name__ == "__main__":
    main()
