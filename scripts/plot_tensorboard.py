"""Plot SB3 TensorBoard scalars (episode reward and the PFPN particle statistics) against timesteps.

Example (after ``make train``)::

    python scripts/plot_tensorboard.py runs/ppo_pfpn_HalfCheetahBulletEnv-v0_0/tb --out scalars.png

Reads the event files with TensorBoard's ``EventAccumulator`` (no TensorFlow needed).
"""

from __future__ import annotations

import argparse

from sb3_pfpn.plotting import DEFAULT_SCALAR_TAGS, plot_tensorboard_scalars


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("logdir", help="TensorBoard log folder (SB3's tensorboard_log, or one run inside it)")
    parser.add_argument("--out", default="scalars.png", help="PNG path")
    parser.add_argument("--tags", nargs="+", default=list(DEFAULT_SCALAR_TAGS), help="scalar tags (missing ones are skipped)")
    args = parser.parse_args()
    data = plot_tensorboard_scalars(args.logdir, tags=args.tags, out=args.out)
    for tag, runs in data.items():
        for run, (steps, values) in runs.items():
            print(f"{tag} [{run}]: {len(steps)} points, last {values[-1]:.4g} at step {steps[-1]}")
    print(f"Figure: {args.out}")


if __name__ == "__main__":
    main()
