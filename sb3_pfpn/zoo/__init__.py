"""rl_zoo3 integration: the package's algorithm in the zoo's tables, pre-training checks, PFPN search spaces.

The zoo itself is not re-implemented: :func:`add_dpg_to_zoo` adds :class:`~sb3_pfpn.DPG`
under the name ``dpg`` to ``rl_zoo3.utils.ALGOS`` (the table every zoo script reads) and its
Optuna sampler to ``rl_zoo3.hyperparams_opt``; :func:`check_hyperparams` refuses a bad
hyperparameter entry before anything is built; :func:`add_pfpn_search` makes ``-optimize``
search the PFPN knobs. ``python -m sb3_pfpn.zoo.train`` / ``python -m sb3_pfpn.zoo.enjoy``
(``sb3-pfpn-train`` / ``sb3-pfpn-enjoy``) do all of this, then run the zoo's own scripts.
"""

from __future__ import annotations

from sb3_pfpn.zoo.checks import (
    ZOO_KEYS,
    check_algo,
    check_env_id,
    check_hyperparams,
    eval_policy_kwargs,
    is_pfpn_policy,
    load_hyperparams,
    resolve_policy,
)
from sb3_pfpn.zoo.optimize import add_pfpn_search, sample_dpg_params, sample_pfpn_params

__all__ = [
    "ZOO_KEYS",
    "add_dpg_to_zoo",
    "add_pfpn_search",
    "check_algo",
    "check_env_id",
    "check_hyperparams",
    "eval_policy_kwargs",
    "is_pfpn_policy",
    "load_hyperparams",
    "resolve_policy",
    "sample_dpg_params",
    "sample_pfpn_params",
]


def add_dpg_to_zoo() -> None:
    """Add ``dpg`` to rl_zoo3's algorithm table and its Optuna sampler/converter tables (idempotent).

    :raises ImportError: when rl_zoo3 is not installed (``pip install sb3-pfpn[zoo]``)
    """
    try:
        from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
        from rl_zoo3.utils import ALGOS
    except ImportError as error:  # pragma: no cover - rl_zoo3 is a test dependency
        raise ImportError("The zoo integration needs rl_zoo3: pip install 'sb3-pfpn[zoo]'") from error

    from sb3_pfpn.dpg import DPG
    from sb3_pfpn.zoo.optimize import convert_dpg_params

    ALGOS.setdefault("dpg", DPG)
    HYPERPARAMS_SAMPLER.setdefault("dpg", sample_dpg_params)
    HYPERPARAMS_CONVERTER.setdefault("dpg", convert_dpg_params)
