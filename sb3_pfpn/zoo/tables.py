"""rl_zoo3's tables as the package extends them (``dpg`` in the algorithm, sampler and converter
tables) and the check that the ``zoo`` extra is installed."""

from __future__ import annotations

import importlib.util

__all__ = ["ZOO_EXTRA_MODULES", "add_dpg_to_zoo", "require_zoo_extra"]

#: The modules the zoo entry points import, each with the distribution that provides it.
ZOO_EXTRA_MODULES = {"yaml": "PyYAML", "rl_zoo3": "rl_zoo3", "optuna": "optuna", "requests": "requests"}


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
