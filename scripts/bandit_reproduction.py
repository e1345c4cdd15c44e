"""``python -m sb3_pfpn.experiments.dpg_paper bandit``, kept for the command lines the results pages cite."""

from __future__ import annotations

from sb3_pfpn.experiments.dpg_paper.bandit import main

if __name__ == "__main__":
    main()
