"""The built distributions, installed as a pip user would: sdist + wheel, one fresh virtualenv per extra.

``python -m build`` makes the sdist and the wheel and ``twine check`` reads their metadata. Each
venv gets ``torch==2.13.0`` first (an unpinned resolution would pull a CUDA build), then the
wheel with one extra only, and runs that extra's documented commands from a folder outside the
source tree, at a cut budget (``-n``, ``--n-trials``, ``--timesteps`` on the command line).

Marked ``packaging`` (fresh venvs take minutes); ``make test-packaging`` runs them.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import tarfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TORCH = "torch==2.13.0"
YAMLS = ("a2c", "ddpg", "dpg", "ppo", "sac", "td3", "tqc")

pytestmark = pytest.mark.packaging
#: ``make_venv(extra)``: a fresh venv with torch and the wheel (``[extra]`` when given); its ``bin/``.
MakeVenv = Callable[[str | None], Path]


def _run(args: list[str | Path], cwd: Path, timeout: int = 900, check: bool = True) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MPLBACKEND="Agg", OMP_NUM_THREADS="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    result = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if check and result.returncode != 0:
        raise AssertionError(f"{args} exited {result.returncode}:\n{(result.stdout + result.stderr)[-4000:]}")
    return result


@pytest.fixture(scope="module")
def dists(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--outdir", out, ROOT], cwd=ROOT)
    wheel, sdist = next(out.glob("*.whl")), next(out.glob("*.tar.gz"))
    _run([sys.executable, "-m", "twine", "check", "--strict", wheel, sdist], cwd=ROOT)
    return {"wheel": wheel, "sdist": sdist}


def test_wheel_contents(dists: dict[str, Path]) -> None:
    names = set(zipfile.ZipFile(dists["wheel"]).namelist())
    for algo in YAMLS:
        assert f"sb3_pfpn/zoo_hyperparams/{algo}.yml" in names
    assert "sb3_pfpn/py.typed" in names and "sb3_pfpn/version.txt" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert "sb3_pfpn/export/__init__.py" in names
    metadata = zipfile.ZipFile(dists["wheel"]).read(next(n for n in names if n.endswith("METADATA"))).decode()
    for line in ("License: MIT", "Classifier: Development Status", "Project-URL:", "Provides-Extra: export"):
        assert line in metadata, line


def test_sdist_contents(dists: dict[str, Path]) -> None:
    with tarfile.open(dists["sdist"]) as sdist:
        names = {n.split("/", 1)[1] for n in sdist.getnames() if "/" in n}
    for path in ("LICENSE", "CHANGELOG.md", "setup.py", "zoo_hyperparams/ppo.yml", "tests/test_zoo_hyperparams.py"):
        assert path in names, path
    assert "docs/guide/deploy.md" in names and "scripts/train_pfpn.py" in names


@pytest.fixture
def make_venv(tmp_path: Path, dists: dict[str, Path]) -> MakeVenv:
    def make(extra: str | None) -> Path:
        venv = tmp_path / f"venv-{extra or 'bare'}"
        _run([sys.executable, "-m", "venv", venv], cwd=tmp_path)
        pip = [venv / "bin" / "python", "-m", "pip", "install", "-q"]
        _run([*pip, TORCH], cwd=tmp_path)
        _run([*pip, f"{dists['wheel']}[{extra}]" if extra else dists["wheel"]], cwd=tmp_path)
        return venv / "bin"

    return make


def test_bare_install_imports_and_its_clis_name_the_extra(make_venv: MakeVenv, tmp_path: Path) -> None:
    bin_ = make_venv(None)
    _run(
        [bin_ / "python", "-c", "import sb3_pfpn; from stable_baselines3 import PPO; PPO('PFPNMlpPolicy', 'Pendulum-v1')"],
        tmp_path,
    )
    for command in ("sb3-pfpn-train", "sb3-pfpn-enjoy", "python -m sb3_pfpn.zoo.records"):
        result = _run(_cli(bin_, f"{command} -h"), tmp_path, check=False)
        assert result.returncode != 0
        assert "pip install 'sb3-pfpn[zoo]'" in result.stderr and "Traceback" not in result.stderr, result.stderr


def _cli(bin_: Path, line: str) -> list[str | Path]:
    """``line`` as arguments, its program taken from the venv's ``bin/``."""
    program, *args = shlex.split(line)
    return [bin_ / program, *args]


def test_zoo_extra_trains_enjoys_and_optimizes_with_the_packaged_yaml(make_venv: MakeVenv, tmp_path: Path) -> None:
    bin_ = make_venv("zoo")
    work = tmp_path / "work"  # outside the source tree: the YAML comes from the wheel
    work.mkdir()
    for line in (
        "sb3-pfpn-train --algo ppo --env Pendulum-v1 --conf-file zoo_hyperparams/ppo.yml -n 256",
        "sb3-pfpn-enjoy --algo ppo --env Pendulum-v1 -f logs --no-render -n 50",
        "python -m rl_zoo3.enjoy --algo ppo --env Pendulum-v1 --gym-packages sb3_pfpn -f logs --no-render -n 50",
        "sb3-pfpn-train --algo dpg --env Pendulum-v1 -n 64",  # no --conf-file: the wheel's dpg.yml
        "sb3-pfpn-train --algo sac --env Pendulum-v1 --conf-file sac.yml -optimize --n-trials 2 -n 200 "
        "--n-evaluations 1 --eval-episodes 1 --storage logs/s.log --study-name s",
    ):
        _run(_cli(bin_, line), work)
    assert list((work / "logs" / "sac").glob("report_*.csv")), "the -optimize report (pandas) was not written"


def test_bench_extra_runs_and_reports(make_venv: MakeVenv, tmp_path: Path) -> None:
    bin_ = make_venv("bench")
    for line in (
        "python -m sb3_pfpn.benchmark run --algos ppo --policies gaussian pfpn --envs ReacherBulletEnv-v0 --seeds 0 "
        "--timesteps 512 --eval-freq 512 --eval-episodes 1 --results r.jsonl --workers 1",
        "python -m sb3_pfpn.benchmark report --results r.jsonl",
    ):
        _run(_cli(bin_, line), tmp_path)


def test_export_extra_exports_and_runs_onnx(make_venv: MakeVenv, tmp_path: Path) -> None:
    bin_ = make_venv("export")
    script = (
        "import numpy as np, sb3_pfpn; from stable_baselines3 import SAC; from sb3_pfpn.export import *\n"
        "m = SAC('PFPNMlpPolicy', 'Pendulum-v1', seed=0); obs = np.stack([m.observation_space.sample() for _ in range(100)])\n"
        "e, _ = m.predict(obs, deterministic=True); p = export_onnx(m, 'a.onnx')\n"
        "assert abs(onnx_predict(p, obs) - e).max() < 1e-5\n"
        "save_policy(m, 'pf'); r, _ = load_policy('pf').predict(obs, deterministic=True); assert (r == e).all()\n"
    )
    _run([bin_ / "python", "-c", script], tmp_path)
