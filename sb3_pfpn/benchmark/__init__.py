"""Benchmark runner: a grid of (algorithm x policy family x env x seed) jobs, run and aggregated.

The learning tiers (docs/guide/benchmark.md, 'The tiers'): policies side by side (SB3's
Gaussian ``MlpPolicy``, the DISCRETE baseline ``DiscretizedMlpPolicy``, ``PFPNMlpPolicy``) under
the same hyperparameters, periodic evaluation of the deterministic policy on a separate env,
final return and area under the curve,
interquartile mean with 95% stratified-bootstrap confidence intervals (rliable).

- :mod:`~sb3_pfpn.benchmark.grid`: the settings and the jobs (each job is one command line);
- :mod:`~sb3_pfpn.benchmark.gridfile`: grids as YAML files (``benchmarks/grids/*.yml``), checked
  before any job starts;
- :mod:`~sb3_pfpn.benchmark.run`: one job (train, evaluate, append a JSON line), and many,
  skipping those already in the results file;
- :mod:`~sb3_pfpn.benchmark.engines`: the engines that run a grid: local processes, or Ray tasks
  on one machine or a cluster (the driver alone appends the records; retries; killed workers
  rescheduled);
- :mod:`~sb3_pfpn.benchmark.report`: the rliable table and the learning-curve PNGs;
- :mod:`~sb3_pfpn.benchmark.overhead`: what an engine costs per job, and a simulated large grid.

Command line: ``python -m sb3_pfpn.benchmark {run,jobs,job,report} --help``.
"""

from sb3_pfpn.benchmark.engines import run_grid
from sb3_pfpn.benchmark.grid import ALGO_SETTINGS, POLICY_FAMILIES, Job, expand_grid
from sb3_pfpn.benchmark.gridfile import GridError, GridSpec, load_grid
from sb3_pfpn.benchmark.report import aggregate, plot_curves, write_report
from sb3_pfpn.benchmark.run import load_records, run_job, run_jobs

__all__ = [
    "ALGO_SETTINGS",
    "POLICY_FAMILIES",
    "GridError",
    "GridSpec",
    "Job",
    "aggregate",
    "expand_grid",
    "load_grid",
    "load_records",
    "plot_curves",
    "run_grid",
    "run_job",
    "run_jobs",
    "write_report",
]
