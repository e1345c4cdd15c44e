"""The benchmark runner's Ray engine on a real Ray cluster (``ray start --head`` on this machine, 2 CPUs).

Marked ``cluster`` (outside the default suite: starting Ray and its workers takes tens of
seconds here); ``make test-cluster`` runs them, and so does ``.ci/run``.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sb3_pfpn.benchmark import load_records
from sb3_pfpn.benchmark.engines import failures_path
from sb3_pfpn.benchmark.overhead import job_processes

pytest.importorskip("ray", reason="the cluster extra is not installed: pip install -e '.[cluster]'")

pytestmark = pytest.mark.cluster

#: Tiny A2C jobs on Pendulum (8 envs x 5 steps per update).
TINY = ["--algos", "a2c", "--envs", "Pendulum-v1", "--eval-episodes", "1", "--no-progress"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """A one-node Ray cluster started as a user would (``ray start --head``), stopped at the end."""
    port = _free_port()
    home = tmp_path_factory.mktemp("ray")
    # Token authentication, as Ray documents it for a cluster: the token is made before `ray start --head`
    # (Ray >= 2.61 no longer makes one there) and every process that joins reads the same one. An explicit
    # address needs the mode set. The file is the test's own, so a user's ~/.ray/auth_token is left alone.
    token = home / "auth_token"
    token.write_text(secrets.token_hex(32), encoding="utf-8")
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token), "OMP_NUM_THREADS": "1"}
    env = dict(os.environ, **auth)
    log = home / "head.log"
    ray_cli = str(Path(sys.executable).parent / "ray")
    command = [ray_cli, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false"]
    command += ["--disable-usage-stats", "--block"]
    with log.open("w") as f:
        head = subprocess.Popen(command, stdout=f, stderr=subprocess.STDOUT, env=env)
    deadline = time.monotonic() + 120
    while "Ray runtime started" not in log.read_text() and time.monotonic() < deadline:
        assert head.poll() is None, log.read_text()
        time.sleep(0.5)
    assert "Ray runtime started" in log.read_text(), log.read_text()
    yield {"address": f"127.0.0.1:{port}", "head": str(head.pid), **auth}
    head.send_signal(signal.SIGTERM)  # `ray start --block` stops the processes it started
    head.wait(timeout=60)


def _cli(*args: str, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sb3_pfpn.benchmark", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=dict(os.environ, **env),
        check=False,
        timeout=600,
    )


def _interruptible() -> None:
    """In the driver's process before ``exec``: SIGINT back to its default, as in a terminal.

    A shell runs background jobs (``make test-cluster &``, ``nohup``, many CI runners) with SIGINT
    ignored, their children inherit that, and Python then leaves Ctrl-C ignored; the driver's
    reaction to Ctrl-C could not be tested there.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _driver(*args: str, cwd: Path, env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "sb3_pfpn.benchmark", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=dict(os.environ, **env),
        preexec_fn=_interruptible,
    )


def _job_processes(head: int) -> list[int]:
    """Ray worker processes of this test's cluster (descendants of ``ray start``) running a benchmark job now."""
    return job_processes(ancestor=head)


def _keys(path: Path) -> list[str]:
    return [r["key"] for r in load_records(path)]


def test_grid_on_the_cluster_end_to_end_and_resumed(cluster: dict[str, str], tmp_path: Path) -> None:
    results = tmp_path / "tiny.jsonl"
    env = {k: v for k, v in cluster.items() if k not in ("address", "head")}
    grid = [*TINY, "--policies", "gaussian", "pfpn", "--seeds", "0", "1", "--timesteps", "200", "--eval-freq", "100"]
    grid += ["--results", str(results), "--engine", "ray", "--address", cluster["address"]]
    first = _cli("run", *grid, cwd=tmp_path, env=env)
    assert first.returncode == 0, first.stdout + first.stderr
    assert "4 jobs to run, 0 already in" in first.stdout
    records = load_records(results)
    assert sorted(r["label"] for r in records) == ["gaussian", "gaussian", "pfpn10", "pfpn10"]
    assert len(set(_keys(results))) == 4
    for r in records:  # the same records as the local engine's
        assert [p["timesteps"] for p in r["curve"]] == [0, 104, 200]  # 8 envs: 104 is the first step count >= 100
        assert r["final_return"] == r["curve"][-1]["mean_return"] < 0
        assert " job --algo a2c " in r["machine"]["command"] and "--threads 1" in r["machine"]["command"]
    assert "| a2c | Pendulum-v1 | pfpn10 | 2 |" in (tmp_path / "tiny.md").read_text(encoding="utf-8")
    assert not failures_path(results).exists()
    again = _cli("run", *grid, cwd=tmp_path, env=env)
    assert again.returncode == 0, again.stderr
    assert "0 jobs to run, 4 already in" in again.stdout and len(load_records(results)) == 4


def test_killed_worker_is_rescheduled_and_recorded_once(cluster: dict[str, str], tmp_path: Path) -> None:
    results = tmp_path / "kill.jsonl"
    env = {k: v for k, v in cluster.items() if k not in ("address", "head")}
    grid = [*TINY, "--policies", "gaussian", "--seeds", "0", "1", "2", "--timesteps", "3000", "--eval-freq", "1000"]
    driver = _driver(
        "run", *grid, "--results", str(results), "--engine", "ray", "--address", cluster["address"], cwd=tmp_path, env=env
    )
    deadline, killed = time.monotonic() + 180, None
    while killed is None and time.monotonic() < deadline and driver.poll() is None:
        running = _job_processes(int(cluster["head"]))
        if running:
            time.sleep(1.0)  # well into the job
            os.kill(running[0], signal.SIGKILL)
            killed = running[0]
        time.sleep(0.2)
    out, err = driver.communicate(timeout=600)
    assert killed is not None, "no job process was seen running\n" + out + err
    assert driver.returncode == 0, out + err
    keys = _keys(results)
    assert len(keys) == 3 and len(set(keys)) == 3  # every job recorded, none twice, the killed one too
    assert not failures_path(results).exists()  # Ray rescheduled the killed task; no attempt failed
    with pytest.raises(ProcessLookupError):
        os.kill(killed, 0)


def test_driver_stopped_halfway_resumes_without_duplicates(cluster: dict[str, str], tmp_path: Path) -> None:
    results = tmp_path / "resume.jsonl"
    env = {k: v for k, v in cluster.items() if k not in ("address", "head")}
    grid = [*TINY, "--policies", "gaussian", "pfpn", "--seeds", "0", "1", "2", "--timesteps", "200", "--eval-freq", "100"]
    grid += ["--results", str(results), "--engine", "ray", "--address", cluster["address"]]
    driver = _driver("run", *grid, cwd=tmp_path, env=env)
    deadline = time.monotonic() + 180
    while not load_records(results) and time.monotonic() < deadline and driver.poll() is None:
        time.sleep(0.2)
    driver.send_signal(signal.SIGINT)  # Ctrl-C
    out, err = driver.communicate(timeout=120)
    assert driver.returncode != 0, out + err
    done = len(_keys(results))
    assert 1 <= done < 6, out + err
    again = _cli("run", *grid, cwd=tmp_path, env=env)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"{6 - done} jobs to run, {done} already in" in again.stdout
    keys = _keys(results)
    assert len(keys) == 6 and len(set(keys)) == 6


_RUN_GRID = """
import json, sys
import ray
from sb3_pfpn.benchmark import Job
from sb3_pfpn.benchmark.engines import run_grid
from sb3_pfpn.benchmark.run import run_job

good = Job("a2c", "gaussian", "Pendulum-v1", 0, 200, eval_freq=100, eval_episodes=1)
bad = Job("a2c", "gaussian", "NoSuchEnv-v0", 0, 200, eval_freq=100, eval_episodes=1)  # fails on the worker
failed = run_grid([good, bad, good], sys.argv[1], engine="ray", address=sys.argv[2], retries=1, progress=False, runner=run_job)
print(json.dumps({"failed": failed, "bad": bad.key, "good": good.key, "connected": ray.is_initialized()}))
"""


def test_failed_job_is_recorded_with_its_traceback_and_retried(cluster: dict[str, str], tmp_path: Path) -> None:
    results = tmp_path / "fail.jsonl"
    env = dict(os.environ, **{k: v for k, v in cluster.items() if k not in ("address", "head")})
    out = subprocess.run(
        [sys.executable, "-c", _RUN_GRID, str(results), cluster["address"]],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=600,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["failed"] == [summary["bad"]]
    assert _keys(results) == [summary["good"]]  # listed twice, run and recorded once
    attempts = [json.loads(line) for line in failures_path(results).read_text().splitlines()]
    assert [a["attempt"] for a in attempts] == [1, 2] and {a["key"] for a in attempts} == {summary["bad"]}
    for a in attempts:
        assert a["error"].startswith("ValueError: env id 'NoSuchEnv-v0' is not registered")
        assert a["traceback"].startswith("Traceback (most recent call last):") and "check_env_id" in a["traceback"]
        assert a["engine"] == "ray" and a["job"]["env_id"] == "NoSuchEnv-v0"
    assert not summary["connected"]  # the driver disconnected from the cluster it joined
