"""The DPG paper (Silver et al. 2014), reproduced with the package's own ``DPG``: the continuous
bandit of section 5.1 (:mod:`.bandit`), the standard tasks of section 5.2 (:mod:`.standard_tasks`,
where their agents go: ``trace``) with their tile-coded linear learners (:mod:`.learners`:
COPDAC-Q's twin, the stochastic actor-critic ``StochasticActorCritic`` -- the paper's SAC, not SB3's
-- and ``OffPAC``), and the check of ``DPG``'s defaults (:mod:`.defaults_check`). Each study runs as
``python -m sb3_pfpn.experiments.dpg_paper <study>`` (the list: ``python -m sb3_pfpn.experiments.dpg_paper --help``).
"""
