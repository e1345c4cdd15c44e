"""The lab: every paper reproduction and study behind the published results, above the library.

One subpackage per group of studies, each study a module with ``main(argv)`` run as
``python -m sb3_pfpn.experiments.<group> <study> [args...]`` (``python -m sb3_pfpn.experiments.<group> --help``
lists them; the lab files in ``scripts/`` are shims kept for cited command lines; training grids are
benchmark grids in ``benchmarks/grids/``):

- :mod:`sb3_pfpn.experiments.pfpn_claims`: the PFPN paper's claims -- the multi-goal toy, the
  ablations, the deterministic rules, the paper-budget runs (``benchmarks/grids/paper_budget.yml``);
- :mod:`sb3_pfpn.experiments.dpg_paper`: the DPG paper -- the continuous bandit, the standard
  tasks with their linear SAC/OffPAC learners, the defaults check;
- :mod:`sb3_pfpn.experiments.cost`: what a particle policy costs -- throughput, scaling, DPG
  update speed.

Nothing in the library (``sb3_pfpn.common``, the algorithm rooms, ``sb3_pfpn.dpg``, ``envs``,
``export``, ``zoo``, ``benchmark``) imports from here (the import-layer contract in setup.cfg).
"""
