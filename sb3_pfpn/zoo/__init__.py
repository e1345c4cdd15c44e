"""rl_zoo3 integration: the package's algorithms in the zoo's algorithm table.

The zoo itself is not re-implemented: :func:`add_dpg_to_zoo` adds :class:`~sb3_pfpn.DPG`
under the name ``dpg`` to ``rl_zoo3.utils.ALGOS`` (the table every zoo script reads).
"""

from __future__ import annotations


def add_dpg_to_zoo() -> None:
    """Add ``dpg`` to rl_zoo3's algorithm table (idempotent).

    :raises ImportError: when rl_zoo3 is not installed (``pip install sb3-pfpn[zoo]``)
    """
    try:
        from rl_zoo3.utils import ALGOS
    except ImportError as error:  # pragma: no cover - rl_zoo3 is a test dependency
        raise ImportError("The zoo integration needs rl_zoo3: pip install 'sb3-pfpn[zoo]'") from error

    from sb3_pfpn.dpg import DPG

    ALGOS.setdefault("dpg", DPG)
