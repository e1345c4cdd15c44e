"""``python -m sb3_pfpn.experiments.cost profile_step``, kept for the command lines the results pages cite."""

from __future__ import annotations

from sb3_pfpn.experiments.cost.profile_step import main

if __name__ == "__main__":
    main()
