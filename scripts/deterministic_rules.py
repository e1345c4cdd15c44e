"""``python -m sb3_pfpn.experiments.pfpn_claims deterministic_rules``, kept for the command lines the results pages cite."""

from __future__ import annotations

from sb3_pfpn.experiments.pfpn_claims.deterministic_rules import main

if __name__ == "__main__":
    main()
