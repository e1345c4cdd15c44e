"""The PFPN paper's claims, measured: the multi-goal toy (:mod:`.multigoal`, :mod:`.multigoal_report`),
the ablations (:mod:`.ablation_report`), the deterministic rules (:mod:`.deterministic_rules`); the
paper-budget runs are a benchmark grid (``benchmarks/grids/paper_budget.yml``).
"""
