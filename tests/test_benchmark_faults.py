"""The benchmark runner under faults: a driver SIGKILLed mid-grid and restarted, a record finished
while no driver was there, two processes for one key, a results file whose last line was cut
short, and a run without the ``bench`` extra. After each: exactly one record per finished key,
no job running twice at once, nothing lost that had finished. (A killed job process and a job
that raises: ``tests/test_benchmark.py``.)"""

from __future__ import annotations

import gzip
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from sb3_pfpn.benchmark import Job, load_records
from sb3_pfpn.benchmark.engines import read_record, record_path, run_grid
from sb3_pfpn.benchmark.run import append_record

GRID = ["--algos", "a2c", "--policies", "gaussian", "--envs", "Pendulum-v1", "--seeds", "0", "1", "--timesteps", "6000"]
GRID += ["--eval-freq", "2000", "--eval-episodes", "1", "--no-progress"]


def _children(pid: int) -> list[int]:
    """The job processes (``sb3_pfpn.benchmark job``) whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if not entry.name.isdigit():
                continue
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid and b"sb3_pfpn.benchmark\x00job\x00" in (entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text()


@pytest.mark.cluster  # two drivers, four job processes: about a minute here (make test-cluster)
def test_a_driver_killed_mid_grid_takes_its_jobs_with_it_and_a_restart_records_each_once(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    command = [sys.executable, "-m", "sb3_pfpn.benchmark", "run", *GRID, "--results", str(results), "--workers", "2"]
    driver = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    children, deadline = [], time.monotonic() + 120
    while len(children) < 2 and driver.poll() is None and time.monotonic() < deadline:
        children = _children(driver.pid)
        time.sleep(0.2)
    assert len(children) == 2, "the driver did not start both jobs"
    driver.send_signal(signal.SIGKILL)  # no handler runs: the driver cannot stop its jobs itself
    driver.wait()
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(c) for c in children), "job processes outlived their SIGKILLed driver"
    assert load_records(results) == []
    again = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, check=False)
    assert again.returncode == 0, again.stderr
    keys = [r["key"] for r in load_records(results)]
    assert len(keys) == 2 == len(set(keys))


def test_a_record_finished_while_no_driver_was_there_is_appended_without_a_rerun(tmp_path: Path) -> None:
    results, log_dir = tmp_path / "r.jsonl", tmp_path / "logs"
    job = Job("a2c", "gaussian", "Pendulum-v1", 0, 200, eval_freq=100, eval_episodes=1)
    log_dir.mkdir()
    handed_over = {"key": job.key, "final_return": -1.0, "marker": "finished before the driver died"}
    record_path(log_dir, job).write_text(json.dumps(handed_over), encoding="utf-8")
    assert run_grid([job], results, log_dir=log_dir, progress=False) == []
    assert load_records(results) == [handed_over]
    assert not record_path(log_dir, job).exists()  # handed over, then removed
    assert not (log_dir / (job.key.replace("/", "_") + ".log")).exists()  # never run
    # a partial or another job's file is not a record
    record_path(log_dir, job).write_text('{"key": "', encoding="utf-8")
    assert read_record(record_path(log_dir, job), job.key) is None


def test_two_processes_for_one_key_never_run_at_once(tmp_path: Path) -> None:
    """The second waits on the key's lock while the first trains, then finds the record and skips."""
    results = tmp_path / "r.jsonl"
    job = Job("a2c", "gaussian", "Pendulum-v1", 0, 3000, eval_freq=1000, eval_episodes=1)
    first = subprocess.Popen(job.command(str(results)), cwd=tmp_path, stdout=subprocess.PIPE, text=True)
    lock = tmp_path / "r.locks" / (job.key.replace("/", "_") + ".lock")
    deadline = time.monotonic() + 60
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run(job.command(str(results)), cwd=tmp_path, capture_output=True, text=True, check=False)
    first.communicate(timeout=120)
    assert first.returncode == 0 and second.returncode == 0, second.stderr
    assert "already in" in second.stdout and "skipped" in second.stdout
    assert [r["key"] for r in load_records(results)] == [job.key]


def test_a_last_line_cut_short_is_skipped_then_set_aside_and_nothing_is_lost(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    whole = json.dumps({"key": "a", "final_return": 1.0})
    cut = json.dumps({"key": "b", "final_return": 2.0})[:9]
    path.write_text(whole + "\n" + cut, encoding="utf-8")  # a writer killed mid-line
    with pytest.warns(UserWarning, match=r"r.jsonl:2 is a record cut short"):
        assert load_records(path) == [{"key": "a", "final_return": 1.0}]
    append_record(path, {"key": "c"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [r["key"] for r in load_records(path)] == ["a", "c"]
    assert Path(f"{path}.partial").read_text(encoding="utf-8") == cut + "\n"  # kept, not dropped
    # a broken line that is not the last is still an error, and the file is left as it is
    path.write_text(cut + "\n" + whole + "\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"r.jsonl:1 is not valid JSON"):
        load_records(path)


def test_a_gzip_results_file_reads_as_jsonl_and_a_member_cut_short_is_set_aside(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl.gz"
    append_record(path, {"key": "a", "stats": list(range(50))})
    append_record(path, {"key": "b"})
    assert gzip.decompress(path.read_bytes()).decode("utf-8").splitlines() == [
        json.dumps({"key": "a", "stats": list(range(50))}),
        json.dumps({"key": "b"}),
    ]  # one JSONL text to any gzip reader
    assert [r["key"] for r in load_records(path)] == ["a", "b"]
    whole = path.read_bytes()
    cut = gzip.compress(b'{"key": "c"}\n')[:-5]
    path.write_bytes(whole + cut)  # a writer killed mid-member
    with pytest.warns(UserWarning, match=rf"r.jsonl.gz: the last {len(cut)} bytes are a record cut short"):
        assert [r["key"] for r in load_records(path)] == ["a", "b"]
    append_record(path, {"key": "d"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [r["key"] for r in load_records(path)] == ["a", "b", "d"]
    assert Path(f"{path}.partial").read_bytes() == cut  # kept, not dropped
    # a corrupt member that is not the last is an error naming the byte, and the file is left as it is
    broken = whole[:30] + bytes(b ^ 0xFF for b in whole[30:40]) + whole[40:]
    path.write_bytes(broken)
    with pytest.raises(ValueError, match=r"r.jsonl.gz is corrupt at byte 0"):
        load_records(path)
    with pytest.raises(ValueError, match="is corrupt"):
        append_record(path, {"key": "e"})
    assert path.read_bytes() == broken


def test_reports_locks_and_failures_are_named_after_the_stem_of_a_gzip_results_file() -> None:
    from sb3_pfpn.benchmark.engines import failures_path
    from sb3_pfpn.benchmark.records import results_stem

    assert results_stem("a/quick.jsonl.gz") == Path("a/quick") == results_stem("a/quick.jsonl")
    assert failures_path("a/quick.jsonl.gz") == Path("a/quick.failures.jsonl") == failures_path("a/quick.jsonl")


def test_run_without_the_bench_extra_keeps_every_record_and_names_the_extra(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    grid = ["--algos", "a2c", "--policies", "gaussian", "--envs", "Pendulum-v1", "--seeds", "0", "--timesteps", "200"]
    grid += ["--eval-freq", "100", "--eval-episodes", "1", "--no-progress", "--results", str(results)]
    # rliable made unimportable in the driver (its jobs do not need it): as in a venv without the extra
    code = "import runpy, sys; sys.modules['rliable'] = None; runpy.run_module('sb3_pfpn.benchmark', run_name='__main__')"
    out = subprocess.run([sys.executable, "-c", code, "run", *grid], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode != 0
    assert "pip install 'sb3-pfpn[bench]'" in out.stderr and f"every record is in {results}" in out.stderr
    assert len(load_records(results)) == 1


def test_a_published_grid_is_found_by_its_name_outside_a_checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    from sb3_pfpn.benchmark.gridfile import GridError, load_grid, packaged_grids_dir

    for name in ("quick", "quick.yml", "benchmarks/grids/quick.yml"):  # from a folder without benchmarks/
        assert load_grid(name).name == "quick"
    assert (packaged_grids_dir() / "paper_budget.yml").is_file()
    with pytest.raises(GridError, match=r"no grid file .*nosuch.*published: exploration, full, paper_budget, quick"):
        load_grid(tmp_path / "nosuch")
