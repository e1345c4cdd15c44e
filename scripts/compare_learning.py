"""``python -m sb3_pfpn.experiments.pfpn_claims quick_tier``, kept for the command lines the results pages cite."""

from __future__ import annotations

from sb3_pfpn.experiments.pfpn_claims.quick_tier import main

if __name__ == "__main__":
    main()
