"""The layout the architecture page draws: no import cycles, the import-layer contract kept, the
lab above the library, and the 0.2 module paths still importable (deprecated)."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _cycles() -> list[list[str]]:
    grimp = pytest.importorskip("grimp", reason="import-linter (the tests extra) is not installed")
    graph = grimp.build_graph("sb3_pfpn", include_external_packages=False)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for module in sorted(graph.modules):
        if module not in index:
            visit(module)
    return found


def test_no_module_imports_itself_through_others() -> None:
    assert _cycles() == []


def test_the_import_layer_contract_is_kept() -> None:
    lint = Path(sys.executable).with_name("lint-imports")
    if not lint.exists():
        pytest.skip("import-linter (the tests extra) is not installed")
    out = subprocess.run([str(lint), "setup.cfg"], cwd=REPO, capture_output=True, text=True, check=False)
    assert out.returncode == 0 and "1 kept, 0 broken" in out.stdout, out.stdout


def test_the_0_2_module_paths_import_the_moved_modules_with_a_warning() -> None:
    import importlib

    from sb3_pfpn._moved import MOVED

    for old, new in MOVED.items():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            module = importlib.import_module(old)
        assert module is importlib.import_module(new), old
        assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message) for w in caught), old
    from sb3_pfpn.dpg.baselines import SAC  # type: ignore[attr-defined]
    from sb3_pfpn.experiments.dpg_paper.learners import StochasticActorCritic

    assert SAC is StochasticActorCritic


def test_the_dpg_room_holds_the_algorithm_and_its_policies_only() -> None:
    room = sorted(p.name for p in (REPO / "sb3_pfpn" / "dpg").glob("*.py"))
    # the algorithm (dpg.py, its lean incremental loop and its error) and its policies
    assert room == ["__init__.py", "dpg.py", "errors.py", "incremental.py", "policies.py"]
