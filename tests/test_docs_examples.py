"""Every Python, shell and YAML block of README.md, docs/ and zoo_hyperparams/README.md runs verbatim.

The blocks are found and run with Sybil (its MyST code-block lexers): one test per document, its
blocks in order in one namespace, in a fresh working folder that holds links to the source tree's
``zoo_hyperparams/``, ``scripts/`` and the virtualenv (``.venv``), and an empty ``docs/figures/``.

- ``python`` blocks run in this process;
- ``bash`` blocks run with ``bash -euo pipefail``, the virtualenv's ``bin/`` first on ``PATH``;
- ``yaml`` blocks whose first line is ``# <file>.yml`` are written to that file (the commands
  after them read it).

Budgets are cut at run time, never in the text: ``tests/docs_budget/sitecustomize.py`` caps every
``learn()``, ``evaluate_policy`` and Optuna ``optimize`` through environment variables set here
(for the shell blocks it is on their ``PYTHONPATH``; in-process it is installed with monkeypatch).
A block is skipped only by a visible ``<!-- skip: next "reason" -->`` comment in the document
(the ``make`` targets that build the virtualenv, ``pip install`` lines that change it).

Marked ``docs_examples`` (outside the default suite: ~minutes); ``make test-docs`` runs them.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from unittest import SkipTest

import matplotlib
import pytest
from sybil import Example, Sybil
from sybil.parsers.myst import CodeBlockParser, PythonCodeBlockParser, SkipParser

ROOT = Path(__file__).resolve().parents[1]
BUDGET_DIR = Path(__file__).resolve().parent / "docs_budget"
#: The budgets of the executed examples.
BUDGET = {
    "SB3_PFPN_DOCS_MAX_STEPS": "256",
    "SB3_PFPN_DOCS_MAX_EPISODES": "1",
    "SB3_PFPN_DOCS_MAX_TRIALS": "4",
    "SB3_PFPN_DOCS_MAX_SEEDS": "1",
}
SHELL_TIMEOUT_S = 900
DOCUMENTS = sorted(
    [ROOT / "README.md", ROOT / "zoo_hyperparams" / "README.md", *(ROOT / "docs").rglob("*.md")],
    key=lambda p: str(p),
)
DOCUMENTS = [p for p in DOCUMENTS if "_build" not in p.parts]

pytestmark = pytest.mark.docs_examples


def _shell_env() -> dict[str, str]:
    env = dict(os.environ, **BUDGET, MPLBACKEND="Agg")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join([str(BUDGET_DIR), *filter(None, [env.get("PYTHONPATH")])])
    return env


def evaluate_shell(example: Example) -> None:
    """Run a ``bash`` block in the document's working folder; fail with its output's tail."""
    result = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", example.parsed],
        cwd=example.namespace["__cwd__"],
        env=_shell_env(),
        capture_output=True,
        text=True,
        timeout=SHELL_TIMEOUT_S,
    )
    if result.returncode != 0:
        tail = (result.stdout + result.stderr)[-4000:]
        raise AssertionError(f"exit status {result.returncode} of\n{example.parsed}\n---\n{tail}")


def evaluate_yaml(example: Example) -> None:
    """Write a ``yaml`` block named by its first line (``# ppo_pfpn.yml``) into the working folder."""
    first = example.parsed.splitlines()[0].strip()
    name = first.lstrip("#").strip()
    if first.startswith("#") and name.endswith((".yml", ".yaml")) and "/" not in name:
        (Path(example.namespace["__cwd__"]) / name).write_text(example.parsed, encoding="utf-8")


SYBIL = Sybil(
    parsers=[
        PythonCodeBlockParser(),
        CodeBlockParser(language="bash", evaluator=evaluate_shell),
        CodeBlockParser(language="yaml", evaluator=evaluate_yaml),
        SkipParser(),
    ],
    path=str(ROOT),
)


def _workdir(tmp_path: Path) -> Path:
    """A folder laid out as the source tree for the commands: its inputs linked, its outputs fresh."""
    for name in ("zoo_hyperparams", "scripts"):
        (tmp_path / name).symlink_to(ROOT / name)
    (tmp_path / ".venv").symlink_to(Path(sys.executable).parents[1])  # `.venv/bin/python ...` commands
    (tmp_path / "docs" / "figures").mkdir(parents=True)  # where the plotting commands write
    return tmp_path


@pytest.mark.parametrize("path", DOCUMENTS, ids=[str(p.relative_to(ROOT)) for p in DOCUMENTS])
def test_document_blocks_run_verbatim(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    document = SYBIL.parse(path)
    examples = list(document)
    runnable = [e for e in examples if not isinstance(e.parsed, tuple)]  # skip directives parse to tuples
    if not runnable:
        pytest.skip("no code blocks")
    matplotlib.use("Agg")
    cwd = _workdir(tmp_path)
    monkeypatch.chdir(cwd)
    for key, value in BUDGET.items():
        monkeypatch.setenv(key, value)
    spec = importlib.util.spec_from_file_location("_sb3_pfpn_docs_budget", BUDGET_DIR / "sitecustomize.py")
    assert spec is not None and spec.loader is not None
    budget = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(budget)  # its install() at import uses setattr: undo below by reloading originals
    document.namespace["__cwd__"] = str(cwd)
    skipped = 0
    try:
        for example in examples:
            try:
                example.evaluate()
            except SkipTest:
                skipped += 1
    finally:
        _restore_budget_patches()
    if skipped == len(runnable):
        pytest.skip("every block of this document carries a skip comment (see its reasons)")


def _restore_budget_patches() -> None:
    """Undo the in-process budget patches (the wrappers keep the original as ``__wrapped__``)."""
    from optuna.study import Study
    from stable_baselines3.common import callbacks, evaluation
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    from sb3_pfpn.benchmark import grid
    from sb3_pfpn.dpg.dpg import DPG

    gridfile = (
        importlib.import_module("sb3_pfpn.benchmark.gridfile")
        if importlib.util.find_spec("sb3_pfpn.benchmark.gridfile")
        else None
    )

    for owner, name in (
        (OnPolicyAlgorithm, "learn"),
        (OffPolicyAlgorithm, "learn"),
        (DPG, "learn"),
        (evaluation, "evaluate_policy"),
        (callbacks, "evaluate_policy"),
        (Study, "optimize"),
        (grid, "expand_grid"),
        (getattr(gridfile, "GridSpec", None), "jobs"),
    ):
        function = getattr(owner, name, None)
        if getattr(function, "__docs_budget__", False):
            setattr(owner, name, function.__wrapped__)
