"""``python -m sb3_pfpn.experiments.dpg_paper <study> [args...]``: the DPG paper, reproduced.

``python -m sb3_pfpn.experiments.dpg_paper --help`` lists the studies; ``... <study> --help`` shows a study's flags.
"""

from __future__ import annotations

from sb3_pfpn.experiments._cli import dispatch

#: study (a module of this package with ``main(argv)``) -> one-line description
STUDIES: dict[str, str] = {
    "bandit": "the continuous bandit (section 5.1) by the paper's protocol: COPDAC-B vs SAC-B at m = 10, 25, 50",
    "standard_tasks": "the standard tasks (section 5.2) by the paper's protocol: COPDAC-Q vs SAC vs OffPAC, tile coding",
    "trace": "where the 5.2 learners' agents go: first goal, goals reached, where they sit at the end",
    "defaults_check": 'does DPG("MlpPolicy", env) with every default survive and learn on the standard tasks?',
}


def main(argv: list[str] | None = None) -> None:
    """Run the study ``argv[0]`` names with the rest of ``argv`` (default: ``sys.argv[1:]``)."""
    dispatch("sb3_pfpn.experiments.dpg_paper", STUDIES, argv)


if __name__ == "__main__":
    main()
