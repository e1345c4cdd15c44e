"""Gaussian vs PFPN vs DISCRETE PPO on the reference's multi-goal toy (see sb3_pfpn.experiments.pfpn_claims.multigoal).

Example (the published run)::

    OMP_NUM_THREADS=1 nice -n 10 python scripts/multigoal.py --seeds 0 1 2 3 4 --timesteps 80000
"""

from __future__ import annotations

import argparse

from sb3_pfpn.experiments.pfpn_claims.multigoal import POLICIES, run_experiment


def main() -> None:
    """Parse the arguments, run the missing (seed, policy) pairs, rebuild the report."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="sb3_pfpn/MultiGoal-v0", help="sb3_pfpn/MultiGoal-v0 or sb3_pfpn/MultiGoal1D-v0")
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--timesteps", type=int, default=80_000)
    parser.add_argument("--eval-episodes", type=int, default=200, help="stochastic evaluation episodes per run")
    parser.add_argument("--out", default="benchmarks/results/multigoal/multigoal.jsonl", help="JSONL records (resumable)")
    parser.add_argument("--figures", default="docs/figures", help="where the multigoal_*.png figures go")
    parser.add_argument("--report-only", action="store_true", help="rebuild the report from the records, train nothing")
    args = parser.parse_args()

    if not args.report_only:
        run_experiment(args.out, args.env, args.policies, args.seeds, args.timesteps, args.eval_episodes)
    from sb3_pfpn.experiments.pfpn_claims.multigoal_report import write_report

    write_report(args.out, args.env, args.timesteps, args.figures)


if __name__ == "__main__":
    main()
