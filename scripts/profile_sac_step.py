"""Where a SAC ``learn()`` step's time goes: ``scripts/profile_step.py --algo sac`` (kept for old command lines).

Example::

    python scripts/profile_sac_step.py --train-steps 1500 --blocks 20 --block-steps 20
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from profile_step import main  # the script next to this one

if __name__ == "__main__":
    main(["--algo", "sac", *sys.argv[1:]])
