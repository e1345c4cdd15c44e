"""Budgets of the executed docs examples, cut at run time by environment variables (test-only).

``tests/test_docs_examples.py`` puts this folder on ``PYTHONPATH`` of the shell blocks it runs, so
every Python process they start imports it first. The documented commands keep their real
budgets in the text; here, and only when the variable is set,

- ``SB3_PFPN_DOCS_MAX_STEPS``: every ``learn(total_timesteps)`` of SB3 / sb3-contrib / sb3_pfpn
  algorithms runs at most this many steps;
- ``SB3_PFPN_DOCS_MAX_EPISODES``: ``evaluate_policy`` runs at most this many episodes;
- ``SB3_PFPN_DOCS_MAX_TRIALS``: an Optuna ``study.optimize`` runs at most this many trials;
- ``SB3_PFPN_DOCS_MAX_SEEDS``: a benchmark grid (``sb3_pfpn.benchmark.grid.expand_grid``, a grid
  file's ``GridSpec.jobs``) keeps the jobs of its first this many seeds.

The same :func:`install` serves the in-process Python blocks.
"""

from __future__ import annotations

import functools
import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
from collections.abc import Callable
from typing import Any


def _capped(function: Callable[..., Any], name: str, position: int, limit: int) -> Callable[..., Any]:
    """``function`` with its argument ``name`` (positional index ``position``) capped at ``limit``."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if name in kwargs and kwargs[name] is not None:
            kwargs[name] = min(int(kwargs[name]), limit)
        elif len(args) > position and args[position] is not None:
            args = (*args[:position], min(int(args[position]), limit), *args[position + 1 :])
        return function(*args, **kwargs)

    wrapper.__docs_budget__ = True  # type: ignore[attr-defined]
    return wrapper


def _first_seeds(function: Callable[..., Any], limit: int) -> Callable[..., Any]:
    """A function returning benchmark jobs, keeping only the jobs of the first ``limit`` distinct seeds."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        jobs = function(*args, **kwargs)
        seeds = list(dict.fromkeys(job.seed for job in jobs))[:limit]
        return [job for job in jobs if job.seed in seeds]

    wrapper.__docs_budget__ = True  # type: ignore[attr-defined]
    return wrapper


def _after_import(name: str, callback: Callable[[Any], None]) -> None:
    """Call ``callback(module)`` once module ``name`` is imported (now, if it already is)."""
    if name in sys.modules:
        callback(sys.modules[name])
        return

    class Hook(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname: str, path: Any, target: Any = None) -> importlib.machinery.ModuleSpec | None:
            if fullname != name:
                return None
            sys.meta_path.remove(self)
            spec = importlib.util.find_spec(fullname)
            if spec is None or spec.loader is None:
                return spec
            exec_module = spec.loader.exec_module

            def exec_and_patch(module: Any) -> None:
                exec_module(module)
                callback(module)

            spec.loader.exec_module = exec_and_patch  # type: ignore[method-assign]
            return spec

    sys.meta_path.insert(0, Hook())


def install(setattr_: Callable[[Any, str, Any], None] = setattr) -> None:
    """Patch the budget-setting functions named by the environment variables (idempotent).

    :param setattr_: how to set an attribute (``monkeypatch.setattr`` in-process, so it is undone)
    """
    steps = os.environ.get("SB3_PFPN_DOCS_MAX_STEPS")
    if steps:
        from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
        from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

        for cls in (OnPolicyAlgorithm, OffPolicyAlgorithm):  # every algorithm's learn() ends in one of these
            if not getattr(cls.learn, "__docs_budget__", False):
                setattr_(cls, "learn", _capped(cls.learn, "total_timesteps", 1, int(steps)))

        def cap_dpg(module: Any) -> None:  # ... except DPG's lean incremental loop, which runs its own
            cls = getattr(module, "DPG", None)
            if cls is not None and not getattr(cls.learn, "__docs_budget__", False):
                setattr_(cls, "learn", _capped(cls.learn, "total_timesteps", 1, int(steps)))

        _after_import("sb3_pfpn.dpg.dpg", cap_dpg)
    episodes = os.environ.get("SB3_PFPN_DOCS_MAX_EPISODES")
    if episodes:
        from stable_baselines3.common import callbacks, evaluation

        if not getattr(evaluation.evaluate_policy, "__docs_budget__", False):
            capped = _capped(evaluation.evaluate_policy, "n_eval_episodes", 2, int(episodes))
            setattr_(evaluation, "evaluate_policy", capped)
            setattr_(callbacks, "evaluate_policy", capped)  # EvalCallback imported it before this ran
    seeds = os.environ.get("SB3_PFPN_DOCS_MAX_SEEDS")
    if seeds:

        def cap_seeds(owner: Any, name: str) -> None:
            function = getattr(owner, name, None)
            if function is not None and not getattr(function, "__docs_budget__", False):
                setattr_(owner, name, _first_seeds(function, int(seeds)))

        # Not imported here: importing sb3_pfpn first would hide a missing `--gym-packages sb3_pfpn`.
        _after_import("sb3_pfpn.benchmark.grid", lambda grid: cap_seeds(grid, "expand_grid"))
        _after_import("sb3_pfpn.benchmark.gridfile", lambda gridfile: cap_seeds(getattr(gridfile, "GridSpec", None), "jobs"))
    trials = os.environ.get("SB3_PFPN_DOCS_MAX_TRIALS")
    if trials:
        try:
            from optuna.study import Study
        except ImportError:
            return
        if not getattr(Study.optimize, "__docs_budget__", False):
            setattr_(Study, "optimize", _capped(Study.optimize, "n_trials", 2, int(trials)))


install()
