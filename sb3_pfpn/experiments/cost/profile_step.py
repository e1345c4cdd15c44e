"""Where a ``learn()`` step's time goes, SB3's Gaussian vs PFPN, interleaved in one process (PPO, SAC, TD3).

A thin command line over :func:`sb3_pfpn.experiments.cost.scaling.step_breakdown` (``torch.set_num_threads(1)``).
Prints a markdown table (µs per step and part) and the load average. ``scripts/profile_step.py`` runs it too
(``scripts/profile_sac_step.py``: with ``--algo sac``).

With ``--width-floor`` (SAC, TD3) it times ``train()`` of the Gaussian, the Gaussian with output layers
as wide as PFPN's logits layer and PFPN instead (:func:`sb3_pfpn.experiments.cost.scaling.width_floor`): how much of
PFPN's extra cost the layer's width alone is.

Example::

    python -m sb3_pfpn.experiments.cost profile_step --algo ppo
    python -m sb3_pfpn.experiments.cost profile_step --algo sac --train-steps 1500 --blocks 20 --block-steps 20
    python -m sb3_pfpn.experiments.cost profile_step --algo td3 --width-floor
"""

from __future__ import annotations

import argparse
import datetime as dt
import os

import torch as th

from sb3_pfpn.experiments.cost.scaling import BREAKDOWN_DEFAULTS, step_breakdown, width_floor

__all__ = ["PARTS", "main", "print_width_floor"]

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
    parser.add_argument(
        "--width-floor", action="store_true", help="SAC/TD3: time train() of the Gaussian, a Gaussian as wide as PFPN, PFPN"
    )
    parser.add_argument("--rounds", type=int, default=10, help="--width-floor: timed rounds")
    parser.add_argument("--gradient-steps", type=int, default=60, help="--width-floor: gradient steps per round")
    args = parser.parse_args(argv)
    if args.width_floor and args.algo == "ppo":
        parser.error("--width-floor is for the off-policy actors: --algo sac or td3")
    th.set_num_threads(1)
    load = os.getloadavg()[0]
    start = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
    if args.width_floor:
        print_width_floor(args, load, start)
        return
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


def print_width_floor(args: argparse.Namespace, load: float, start: str) -> None:
    """Run :func:`sb3_pfpn.experiments.cost.scaling.width_floor` and print its table."""
    train_steps = args.train_steps if args.train_steps is not None else BREAKDOWN_DEFAULTS[args.algo][0]
    us = width_floor(args.algo, args.env, args.particles, train_steps, args.rounds, args.gradient_steps, args.seed)
    name = f"pfpn{args.particles}"
    print(
        f"- {args.algo.upper()} train() on {args.env}, started {start}; 1-min load average before: {load:.2f}; "
        f"{args.rounds} alternated rounds of {args.gradient_steps} gradient steps each, after {train_steps} untimed steps"
    )
    print("")
    print("| model | µs per gradient step (median) | vs the Gaussian |")
    print("|---|---|---|")
    print(f"| gaussian | {us['gaussian']:.0f} | 1.000 |")
    widened = "gaussian, output layers as wide as PFPN's logits layer (m * n outputs in all)"
    print(f"| {widened} | {us['widened']:.0f} | {us['gaussian'] / us['widened']:.3f} |")
    print(f"| {name} | {us[name]:.0f} | {us['gaussian'] / us[name]:.3f} |")
    print("")
    extra = us[name] - us["gaussian"]
    print(f"PFPN's extra {extra:+.0f} µs: the layer's width {us['width']:+.0f}, the mixture's own work {us['mixture']:+.0f}")


if __name__ == "__main__":
    main()
