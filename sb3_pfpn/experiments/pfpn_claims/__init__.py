"""The PFPN paper's claims, measured: the multi-goal toy (:mod:`.multigoal`, :mod:`.multigoal_report`),
the quick-tier learning comparison (:mod:`.quick_tier`, :mod:`.compare_at_steps`), the ablations
(:mod:`.ablations`, :mod:`.ablation_report`), the deterministic rules (:mod:`.deterministic_rules`), the
resampling statistics (:mod:`.weight_windows`); the paper-budget runs are a benchmark grid
(``benchmarks/grids/paper_budget.yml``). Each study runs as ``python -m sb3_pfpn.experiments.pfpn_claims
<study>`` (the list: ``python -m sb3_pfpn.experiments.pfpn_claims --help``).
"""
