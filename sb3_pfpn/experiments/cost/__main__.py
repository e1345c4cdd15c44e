"""``python -m sb3_pfpn.experiments.cost <study> [args...]``: what a particle policy costs.

``python -m sb3_pfpn.experiments.cost --help`` lists the studies; ``... <study> --help`` shows a study's flags.
"""

from __future__ import annotations

from sb3_pfpn.experiments._cli import dispatch

#: study (a module of this package with ``main(argv)``) -> one-line description
STUDIES: dict[str, str] = {
    "throughput": "learn() throughput and predict() latency, SB3's Gaussian vs PFPN (the cost tier)",
    "pool": "pool several throughput runs of one protocol: the paired ratios' median and a 95% interval",
    "scaling": "PPO's cost, PFPN vs the Gaussian, as action dimensions x particles grow, with peak memory",
    "profile_step": "where a learn() step's time goes, Gaussian vs PFPN (PPO, SAC, TD3; --width-floor)",
    "profile_sac_actor": "SAC's actor calls alone (action_log_prob, no-grad, Adam), Gaussian vs PFPN",
    "dpg_updates": "updates per second of DPG's incremental mode, linear and MLP actors",
    "dpg_loop": "DPG's whole incremental loop against MushroomRL's COPDAC_Q, env steps per second",
}


def main(argv: list[str] | None = None) -> None:
    """Run the study ``argv[0]`` names with the rest of ``argv`` (default: ``sys.argv[1:]``)."""
    dispatch("sb3_pfpn.experiments.cost", STUDIES, argv)


if __name__ == "__main__":
    main()
