"""``python -m sb3_pfpn.experiments.pfpn_claims <study> [args...]``: the PFPN paper's claims, measured.

``python -m sb3_pfpn.experiments.pfpn_claims --help`` lists the studies; ``... <study> --help`` shows a study's flags.
"""

from __future__ import annotations

from sb3_pfpn.experiments._cli import dispatch

#: study (a module of this package with ``main(argv)``) -> one-line description
STUDIES: dict[str, str] = {
    "multigoal": "Gaussian vs PFPN vs DISCRETE PPO on the reference's multi-goal toy, and its report",
    "quick_tier": "short learning comparison, SB3's Gaussian vs PFPN (PPO or SAC, the quick tier)",
    "compare_at_steps": "benchmark runs compared at equal steps, across results files and budgets",
    "ablations": "a PFPN ablation grid: the benchmark's jobs with extra policy kwargs (resumable)",
    "ablation_report": "an ablation grid's report: deterministic vs stochastic returns, PPO's per-update diagnostics",
    "deterministic_rules": "a grid's saved PFPN models re-evaluated under each deterministic rule and stochastically",
    "weight_windows": "how the weight statistics behind the resampling criteria evolve in one PPO run",
}


def main(argv: list[str] | None = None) -> None:
    """Run the study ``argv[0]`` names with the rest of ``argv`` (default: ``sys.argv[1:]``)."""
    dispatch("sb3_pfpn.experiments.pfpn_claims", STUDIES, argv)


if __name__ == "__main__":
    main()
