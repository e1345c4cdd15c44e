"""The lab's command line: ``python -m sb3_pfpn.experiments.<group> <study>``, every study's ``--help``, and the
``scripts/`` shims that keep the cited command lines running."""

from __future__ import annotations

import ast
import importlib
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GROUPS = ("cost", "dpg_paper", "pfpn_claims")
#: the user tools of ``scripts/``: command lines of their own, not lab studies
USER_TOOLS = {"train_pfpn.py", "plot_particles.py", "plot_tensorboard.py"}


def studies(group: str) -> dict[str, str]:
    return importlib.import_module(f"sb3_pfpn.experiments.{group}.__main__").STUDIES


@pytest.mark.parametrize("group", GROUPS)
def test_the_group_help_lists_its_studies_and_exits_0(group: str) -> None:
    out = subprocess.run(
        [sys.executable, "-m", f"sb3_pfpn.experiments.{group}", "--help"], capture_output=True, text=True, cwd=ROOT
    )
    assert out.returncode == 0, out.stderr
    assert studies(group) and all(name in out.stdout and line in out.stdout for name, line in studies(group).items())


@pytest.mark.parametrize("group", GROUPS)
def test_an_unknown_study_exits_2_naming_the_known_ones(group: str, capsys: pytest.CaptureFixture[str]) -> None:
    main = importlib.import_module(f"sb3_pfpn.experiments.{group}.__main__").main
    with pytest.raises(SystemExit) as exit_:
        main(["no_such_study"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "unknown study 'no_such_study'" in err and all(name in err for name in studies(group))


@pytest.mark.parametrize(("group", "study"), [(g, s) for g in GROUPS for s in studies(g)])
def test_every_study_is_a_module_whose_main_takes_argv(group: str, study: str, capsys: pytest.CaptureFixture[str]) -> None:
    module = importlib.import_module(f"sb3_pfpn.experiments.{group}.{study}")
    with pytest.raises(SystemExit) as exit_:
        module.main(["--help"])
    assert exit_.value.code == 0 and "usage:" in capsys.readouterr().out


def test_the_dispatcher_hands_the_rest_of_argv_to_the_study(capsys: pytest.CaptureFixture[str]) -> None:
    from sb3_pfpn.experiments.dpg_paper.__main__ import main

    with pytest.raises(SystemExit) as exit_:
        main(["trace", "--help"])
    out = capsys.readouterr().out
    assert exit_.value.code == 0 and "--method" in out
    assert out.startswith("usage: python -m sb3_pfpn.experiments.dpg_paper trace")  # the -m form, not __main__.py
    assert sys.argv[0] != "python -m sb3_pfpn.experiments.dpg_paper trace"  # restored after the study


def test_a_record_names_the_command_line_as_typed() -> None:
    code = "from sb3_pfpn.benchmark.records import machine_info; print(machine_info()['command'])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == f"{sys.executable} -c {shlex.quote(code)}"


def _lab_shims() -> list[Path]:
    return sorted(p for p in (ROOT / "scripts").glob("*.py") if p.name not in USER_TOOLS)


def test_every_lab_script_is_a_thin_shim_over_a_study() -> None:
    shims = _lab_shims()
    assert shims
    for path in shims:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        code = [node for node in tree.body if not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant))]
        lines = sum(node.end_lineno - node.lineno + 1 for node in code)  # type: ignore[operator]
        assert lines <= 15, f"{path.name}: {lines} lines of code, more than a shim"
        imports = [n for n in code if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("sb3_pfpn.")]
        assert any(
            n.module.startswith("sb3_pfpn.experiments.") and [a.name for a in n.names] == ["main"]  # type: ignore[union-attr]
            for n in imports
        ), f"{path.name} does not import its main from sb3_pfpn.experiments"
        assert "python -m sb3_pfpn.experiments." in (ast.get_docstring(tree) or ""), f"{path.name}: say the -m command"


def test_a_command_line_replaced_in_process_is_the_one_named(monkeypatch: pytest.MonkeyPatch) -> None:
    from sb3_pfpn.benchmark.records import command_line

    monkeypatch.setattr(sys, "argv", ["pool_throughput.py", "a.json", "--target", "0.5"])
    assert command_line() == "python pool_throughput.py a.json --target 0.5"
