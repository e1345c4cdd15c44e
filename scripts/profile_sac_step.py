"""``python -m sb3_pfpn.experiments.cost profile_step --algo sac``, kept for the command lines the results pages cite."""

from __future__ import annotations

import sys

from sb3_pfpn.experiments.cost.profile_step import main

if __name__ == "__main__":
    main(["--algo", "sac", *sys.argv[1:]])
