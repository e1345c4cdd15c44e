"""Where a SAC ``learn()`` step's time goes, SB3's Gaussian vs PFPN, interleaved in one process.

A thin command line over :func:`sb3_pfpn.costs.sac_step_breakdown` (``torch.set_num_threads(1)``).
Prints a markdown table (µs per step and part) and the load average.

Example::

    python scripts/profile_sac_step.py --train-steps 1500 --blocks 20 --block-steps 20
"""

from __future__ import annotations

import argparse
import os

import torch as th

from sb3_pfpn.costs import sac_step_breakdown

PARTS = (
    "total",
    "train",
    "action_log_prob",
    "actor_optimizer",
    "critic_optimizer",
    "buffer_sample",
    "train_rest",
    "env_step",
    "collect_rest",
)


def main(argv: list[str] | None = None) -> None:
    """Time both policies' steps by part and print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HalfCheetahBulletEnv-v0")
    parser.add_argument("--particles", type=int, default=10)
    parser.add_argument("--train-steps", type=int, default=1500, help="untimed steps first")
    parser.add_argument("--blocks", type=int, default=20, help="timed learn() blocks per model")
    parser.add_argument("--block-steps", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    load = os.getloadavg()[0]
    parts = sac_step_breakdown(args.env, args.particles, args.train_steps, args.blocks, args.block_steps, args.seed)
    gauss, pfpn = parts.values()
    name = list(parts)[1]
    print(
        f"- 1-min load average before: {load:.2f}; {args.env}, {args.blocks} x {args.block_steps} timed steps each, "
        f"after {args.train_steps} untimed"
    )
    print("")
    print(f"| part | gaussian µs/step | {name} µs/step | difference µs |")
    print("|---|---|---|---|")
    for part in PARTS:
        print(f"| {part} | {gauss[part]:.0f} | {pfpn[part]:.0f} | {pfpn[part] - gauss[part]:+.0f} |")


if __name__ == "__main__":
    main()
