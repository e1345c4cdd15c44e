"""rl_zoo3 integration: the package's algorithm in the zoo's tables, pre-training checks, PFPN search spaces.

The zoo itself is not re-implemented: :func:`add_dpg_to_zoo` adds :class:`~sb3_pfpn.dpg.dpg.DPG`
under the name ``dpg`` to ``rl_zoo3.utils.ALGOS`` (the table every zoo script reads) and its
Optuna sampler to ``rl_zoo3.hyperparams_opt``; :func:`check_hyperparams` refuses a bad
hyperparameter entry before anything is built; :func:`add_pfpn_search` makes ``-optimize``
search the PFPN knobs. ``python -m sb3_pfpn.zoo.train`` / ``python -m sb3_pfpn.zoo.enjoy``
(``sb3-pfpn-train`` / ``sb3-pfpn-enjoy``) do all of this, then run the zoo's own scripts.

Everything here needs the ``zoo`` extra (rl_zoo3, PyYAML, Optuna). This module itself imports
none of it, so that the entry points of a bare install can say so (:func:`require_zoo_extra`)
instead of failing on ``import yaml``; the other names load on first use.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sb3_pfpn.zoo.checks import (
        ZOO_KEYS,
        check_algo,
        check_env_id,
        check_hyperparams,
        eval_policy_kwargs,
        is_pfpn_policy,
        load_hyperparams,
        packaged_conf_dir,
        resolve_conf_file,
        resolve_policy,
    )
    from sb3_pfpn.zoo.optimize import add_pfpn_search, sample_dpg_params, sample_pfpn_params

from sb3_pfpn.zoo.tables import ZOO_EXTRA_MODULES, add_dpg_to_zoo, require_zoo_extra

__all__ = [
    "ZOO_EXTRA_MODULES",
    "ZOO_KEYS",
    "add_dpg_to_zoo",
    "add_pfpn_search",
    "check_algo",
    "check_env_id",
    "check_hyperparams",
    "eval_policy_kwargs",
    "is_pfpn_policy",
    "load_hyperparams",
    "packaged_conf_dir",
    "require_zoo_extra",
    "resolve_conf_file",
    "resolve_policy",
    "sample_dpg_params",
    "sample_pfpn_params",
]

_LAZY = {
    "add_pfpn_search": "sb3_pfpn.zoo.optimize",
    "sample_dpg_params": "sb3_pfpn.zoo.optimize",
    "sample_pfpn_params": "sb3_pfpn.zoo.optimize",
    **dict.fromkeys(
        (
            "ZOO_KEYS",
            "check_algo",
            "check_env_id",
            "check_hyperparams",
            "eval_policy_kwargs",
            "is_pfpn_policy",
            "load_hyperparams",
            "packaged_conf_dir",
            "resolve_conf_file",
            "resolve_policy",
        ),
        "sb3_pfpn.zoo.checks",
    ),
}


def __getattr__(name: str) -> Any:
    """Load the checks and the search-space helpers on first use (they import PyYAML and rl_zoo3)."""
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
