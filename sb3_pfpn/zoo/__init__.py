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

#: The modules the zoo entry points import, each with the distribution that provides it.
ZOO_EXTRA_MODULES = {"yaml": "PyYAML", "rl_zoo3": "rl_zoo3", "optuna": "optuna", "requests": "requests"}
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


def require_zoo_extra(program: str) -> None:
    """Exit with the install command when a module of the ``zoo`` extra is missing.

    :param program: the command's name, for the message (``"sb3-pfpn-train"``)
    :raises SystemExit: naming the missing distributions and ``pip install 'sb3-pfpn[zoo]'``
    """
    missing = [dist for module, dist in ZOO_EXTRA_MODULES.items() if importlib.util.find_spec(module) is None]
    if missing:
        raise SystemExit(
            f"{program}: error: the zoo commands need the 'zoo' extra ({', '.join(missing)} not installed): "
            "pip install 'sb3-pfpn[zoo]'"
        )


def add_dpg_to_zoo() -> None:
    """Add ``dpg`` to rl_zoo3's algorithm table and its Optuna sampler/converter tables (idempotent).

    :raises ImportError: when rl_zoo3 is not installed (``pip install 'sb3-pfpn[zoo]'``)
    """
    try:
        from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
        from rl_zoo3.utils import ALGOS
    except ImportError as error:
        raise ImportError(f"The zoo integration needs the 'zoo' extra ({error}): pip install 'sb3-pfpn[zoo]'") from error

    from sb3_pfpn.dpg import DPG
    from sb3_pfpn.zoo.optimize import convert_dpg_params, sample_dpg_params

    ALGOS.setdefault("dpg", DPG)
    HYPERPARAMS_SAMPLER.setdefault("dpg", sample_dpg_params)
    HYPERPARAMS_CONVERTER.setdefault("dpg", convert_dpg_params)  # type: ignore[arg-type]  # typed after its first entry
