"""Budgets of the executed docs examples, cut at run time by environment variables (test-only).

``tests/test_docs_examples.py`` puts this folder on ``PYTHONPATH`` of the shell blocks it runs, so
every Python process they start imports it first. The documented commands keep their real
budgets in the text; here, and only when the variable is set,

- ``SB3_PFPN_DOCS_MAX_STEPS``: every ``learn(total_timesteps)`` of SB3 / sb3-contrib / sb3_pfpn
  algorithms runs at most this many steps;
- ``SB3_PFPN_DOCS_MAX_EPISODES``: ``evaluate_policy`` runs at most this many episodes;
- ``SB3_PFPN_DOCS_MAX_TRIALS``: an Optuna ``study.optimize`` runs at most this many trials.

The same :func:`install` serves the in-process Python blocks.
"""

from __future__ import annotations

import functools
import os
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
    episodes = os.environ.get("SB3_PFPN_DOCS_MAX_EPISODES")
    if episodes:
        from stable_baselines3.common import callbacks, evaluation

        if not getattr(evaluation.evaluate_policy, "__docs_budget__", False):
            capped = _capped(evaluation.evaluate_policy, "n_eval_episodes", 2, int(episodes))
            setattr_(evaluation, "evaluate_policy", capped)
            setattr_(callbacks, "evaluate_policy", capped)  # EvalCallback imported it before this ran
    trials = os.environ.get("SB3_PFPN_DOCS_MAX_TRIALS")
    if trials:
        try:
            from optuna.study import Study
        except ImportError:
            return
        if not getattr(Study.optimize, "__docs_budget__", False):
            setattr_(Study, "optimize", _capped(Study.optimize, "n_trials", 2, int(trials)))


install()
