"""Where a ``learn()`` step's time goes, SB3's Gaussian vs PFPN, interleaved in one process (PPO, SAC, TD3).

A thin command line over :func:`sb3_pfpn.costs.step_breakdown` (``torch.set_num_threads(1)``).
Prints a markdown table (µs per step and part) and the load average.

Example::

    python scripts/profile_step.py --algo ppo
    python scripts/profile_step.py --algo sac --train-steps 1500 --blocks 20 --block-steps 20
"""

from __future__ import annotations

import argparse
import datetime as dt
import os

import torch as th

from sb3_pfpn.costs import BREAKDOWN_DEFAULTS, step_breakdown

#: The parts printed per algorithm, in order.
PARTS = {
    "sac": ("action_log_prob", "actor_optimizer", "critic_optimizer", "buffer_sample"),
    "td3": ("actor_forward", "actor_target_forward", "actor_optimizer", "critic_optimizer", "buffer_sample"),
    "ppo": ("act_forward", "evaluate_actions", "optimizer"),
}


def main(argv: list[str] | None = None) -> None:
    """Time both policies' steps by part and print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=sorted(PARTS), default="sac")
    parser.add_argument("--env", default="HalfCheetahBulletEnv-v0")
    parser.add_argument("--particles", type=int, default=10)
    parser.add_argument("--train-steps", type=int, help="untimed steps first (default: per algorithm)")
    parser.add_argument("--blocks", type=int, help="timed learn() blocks per model (default: per algorithm)")
    parser.add_argument("--block-steps", type=int, help="steps per block (default: per algorithm)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    load = os.getloadavg()[0]
    start = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
    parts = step_breakdown(args.algo, args.env, args.particles, args.train_steps, args.blocks, args.block_steps, args.seed)
    train_steps, blocks, block_steps = (
        given if given is not None else default
        for given, default in zip(
            (args.train_steps, args.blocks, args.block_steps), BREAKDOWN_DEFAULTS[args.algo], strict=True
        )
    )
    gauss, pfpn = parts.values()
    name = list(parts)[1]
    print(
        f"- {args.algo.upper()} on {args.env}, started {start}; 1-min load average before: {load:.2f}; "
        f"{blocks} x {block_steps} timed steps each, after {train_steps} untimed"
    )
    print("")
    print(f"| part | gaussian µs/step | {name} µs/step | difference µs |")
    print("|---|---|---|---|")
    for part in ("total", "train", *PARTS[args.algo], "train_rest", "env_step", "collect_rest"):
        print(f"| {part} | {gauss[part]:.0f} | {pfpn[part]:.0f} | {pfpn[part] - gauss[part]:+.0f} |")
    print("")
    print(f"PFPN / Gaussian steps/s: {gauss['total'] / pfpn['total']:.3f}")


if __name__ == "__main__":
    main()
