"""Experiments behind the published results: importable, tested, each driven by a thin script.

- :mod:`sb3_pfpn.experiments.multigoal`: Gaussian vs PFPN vs DISCRETE PPO on the reference's
  multi-goal toy (``sb3_pfpn/MultiGoal-v0``), action densities at the start state and the goals
  the rollouts reach (``scripts/multigoal.py``).
"""
