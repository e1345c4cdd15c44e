"""Modules that moved in 0.3 from the library into the lab (``sb3_pfpn.experiments``), importable
from their old paths until 0.4.

:data:`MOVED` maps each old dotted name to its new one. :func:`install` puts a meta-path finder
in front of the import system that answers an import of an old name with the new module itself
(one module object under two names) and a ``DeprecationWarning``. Nothing here imports the lab:
the finder only maps names, and the new module is imported when, and only when, someone imports
an old name.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType
from typing import Any

__all__ = ["MOVED", "install"]

#: old module name -> new module name
MOVED: dict[str, str] = {
    "sb3_pfpn.throughput": "sb3_pfpn.experiments.cost.throughput",
    "sb3_pfpn.costs": "sb3_pfpn.experiments.cost.scaling",
    "sb3_pfpn.dpg.bench": "sb3_pfpn.experiments.cost.dpg_updates",
    "sb3_pfpn.dpg.bandit_experiment": "sb3_pfpn.experiments.dpg_paper.bandit",
    "sb3_pfpn.dpg.baselines": "sb3_pfpn.experiments.dpg_paper.learners",
    "sb3_pfpn.dpg.standard_tasks": "sb3_pfpn.experiments.dpg_paper.standard_tasks",
    "sb3_pfpn.dpg.defaults_check": "sb3_pfpn.experiments.dpg_paper.defaults_check",
    "sb3_pfpn.experiments.multigoal": "sb3_pfpn.experiments.pfpn_claims.multigoal",
    "sb3_pfpn.experiments.multigoal_report": "sb3_pfpn.experiments.pfpn_claims.multigoal_report",
    "sb3_pfpn.experiments.ablation_report": "sb3_pfpn.experiments.pfpn_claims.ablation_report",
    "sb3_pfpn.experiments.deterministic_rules": "sb3_pfpn.experiments.pfpn_claims.deterministic_rules",
}


class _MovedLoader(importlib.abc.Loader):
    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{self.old} moved to {self.new}; import it from there", DeprecationWarning, stacklevel=2)
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        return None  # the new module is executed already

    def get_code(self, fullname: str) -> Any:
        """What ``python -m <old name>`` runs: the new module as ``__main__`` (published command lines keep working)."""
        warnings.warn(f"python -m {self.old}: the module moved to {self.new}", DeprecationWarning, stacklevel=2)
        return compile(
            f"import runpy\nrunpy.run_module({self.new!r}, run_name='__main__', alter_sys=True)\n", self.old, "exec"
        )


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname: str, path: Any, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _MovedLoader(fullname, new))


def install() -> None:
    """Answer imports of :data:`MOVED`'s old names (idempotent)."""
    if not any(isinstance(finder, _MovedFinder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _MovedFinder())
