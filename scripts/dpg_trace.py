"""``python -m sb3_pfpn.experiments.dpg_paper trace``, kept for the command lines the results pages cite."""

from __future__ import annotations

from sb3_pfpn.experiments.dpg_paper.trace import main

if __name__ == "__main__":
    main()
