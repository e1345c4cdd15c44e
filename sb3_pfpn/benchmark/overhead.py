"""What an engine costs: per-job overhead (Ray vs local) and a simulated large grid with killed workers.

``python -m sb3_pfpn.benchmark.overhead --out benchmarks/results/cluster_overhead/cluster_overhead`` measures, on
this machine:

1. **overhead per job**: ``--jobs`` tiny jobs (A2C on Pendulum-v1, 200 steps) one at a time on
   each engine, ``--rounds`` times alternated; a job's overhead is the time from its submission
   to its record on the driver minus its own ``learn()`` time (the record's ``wall_s``), so it
   holds process start, imports, env and model construction, and the engine's scheduling and
   transfer. Medians (and min to max) per engine.
2. **a simulated large grid**: ``--grid-jobs`` tiny jobs on an embedded Ray instance with
   ``--workers`` CPUs, while ``--kills`` running job processes are killed (SIGKILL) at intervals;
   then the results file is checked for lost and duplicate keys, and a rerun must find nothing
   left to run.

Results go to ``<out>.json`` (written after each step) and ``<out>.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from sb3_pfpn.benchmark.engines import failures_path, run_grid
from sb3_pfpn.benchmark.grid import Job
from sb3_pfpn.benchmark.records import load_records, machine_info
from sb3_pfpn.benchmark.run import run_job

__all__ = ["job_processes", "measure_overhead", "simulated_grid", "tiny_jobs"]


def tiny_jobs(n: int, first_seed: int = 0) -> list[Job]:
    """``n`` distinct tiny jobs: A2C on Pendulum-v1, 200 steps, Gaussian and PFPN alternating, one eval episode."""
    families = ("gaussian", "pfpn")
    return [
        Job("a2c", families[i % 2], "Pendulum-v1", first_seed + i // 2, 200, eval_freq=100, eval_episodes=1) for i in range(n)
    ]


def _parent(pid: int) -> int:
    """The parent PID of ``pid`` (0 when it is gone)."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return 0


def job_processes(ancestor: int | None = None) -> list[int]:
    """PIDs of the Ray worker processes running a benchmark job now (title ``ray::sb3_pfpn_job``).

    :param ancestor: only processes descending from this PID (default: this process, whose
        embedded Ray instance started them), so no one else's are touched
    :return: the PIDs
    """
    ancestor = os.getpid() if ancestor is None else ancestor
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if not (entry / "cmdline").read_bytes().startswith(b"ray::sb3_pfpn_job"):
                    continue
            except OSError:
                continue
            pid = parent = int(entry.name)
            while parent > 1 and parent != ancestor:
                parent = _parent(parent)
            if parent == ancestor:
                pids.append(pid)
    return pids


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


def measure_overhead(n_jobs: int, rounds: int, folder: Path) -> dict[str, Any]:
    """Per-job overhead of each engine, one job at a time, the engines alternated ``rounds`` times.

    :param n_jobs: jobs per engine and round
    :param rounds: alternations (local, ray, local, ray, ...)
    :param folder: scratch folder for the results files
    :return: per engine: overhead, latency and learn() time statistics (seconds), total wall per round
    """
    out: dict[str, Any] = {"local": {"overhead": [], "latency": [], "learn": [], "wall": []}}
    out["ray"] = {"overhead": [], "latency": [], "learn": [], "wall": []}
    for r in range(rounds):
        for engine in ("local", "ray"):
            results = folder / f"overhead_{engine}_{r}.jsonl"
            latency: dict[str, float] = {}
            start = time.perf_counter()
            failed = run_grid(
                tiny_jobs(n_jobs), results, engine=engine, workers=1, progress=False, latency=latency, runner=run_job
            )
            out[engine]["wall"].append(time.perf_counter() - start)
            assert not failed, failed
            for record in load_records(results):
                out[engine]["latency"].append(latency[record["key"]])
                out[engine]["learn"].append(record["wall_s"])
                out[engine]["overhead"].append(latency[record["key"]] - record["wall_s"])
    return {engine: {k: _stats(v) for k, v in values.items()} for engine, values in out.items()}


def simulated_grid(n_jobs: int, workers: int, kills: int, folder: Path) -> dict[str, Any]:
    """A large grid of tiny jobs on an embedded Ray instance, with running job processes killed on the way.

    :param n_jobs: jobs in the grid
    :param workers: CPUs of the embedded instance (jobs at a time)
    :param kills: job processes to kill (SIGKILL), spread over the run
    :param folder: scratch folder for the results file
    :return: counts (records, distinct keys, lost, duplicates, failures, kills) and timings
    """
    jobs = tiny_jobs(n_jobs)
    results = folder / "simulated_grid.jsonl"
    killed: list[int] = []
    stop = threading.Event()

    def chaos() -> None:  # kill a running job process every few seconds, after a warm-up
        stop.wait(20.0)
        while len(killed) < kills and not stop.is_set():
            running = [pid for pid in job_processes() if pid not in killed]
            if running:
                time.sleep(0.5)
                try:
                    os.kill(running[0], signal.SIGKILL)
                    killed.append(running[0])
                except ProcessLookupError:
                    pass
            stop.wait(8.0)

    thread = threading.Thread(target=chaos, daemon=True)
    start = time.perf_counter()
    thread.start()
    try:
        failed = run_grid(jobs, results, engine="ray", workers=workers, progress=False, runner=run_job)
    finally:
        stop.set()
        thread.join()
    wall = time.perf_counter() - start
    keys = [r["key"] for r in load_records(results)]
    expected = {j.key for j in jobs}
    rerun_start = time.perf_counter()
    again = run_grid(jobs, results, engine="ray", workers=workers, progress=False, runner=run_job)
    return {
        "jobs": n_jobs,
        "workers": workers,
        "records": len(keys),
        "distinct_keys": len(set(keys)),
        "lost": len(expected - set(keys)),
        "duplicates": len(keys) - len(set(keys)),
        "failed_jobs": len(failed) + len(again),
        "failed_attempts": len(load_records(failures_path(results))),
        "killed_job_processes": len(killed),
        "records_after_rerun": len(load_records(results)),
        "wall_s": wall,
        "rerun_wall_s": time.perf_counter() - rerun_start,
    }


def _markdown(data: dict[str, Any]) -> str:
    lines = ["# Engine overhead and a simulated large grid", ""]
    lines += [f"- command: `{data['command']}`", f"- machine: {data['machine']}", f"- date: {data['date']}"]
    lines += [f"- load average before / after: {data['load_before']} / {data.get('load_after', 'n/a')}", ""]
    if "overhead" in data:
        o = data["overhead"]
        lines += [
            f"Per-job overhead, {data['args']['jobs']} tiny jobs one at a time per engine, {data['args']['rounds']} "
            "round(s) alternated (A2C, Pendulum-v1, 200 steps; overhead = submission to record on the driver minus "
            "the job's learn() time):",
            "",
            "| engine | overhead per job, median (min to max) | latency per job, median | learn() per job, median "
            "| wall per round, median |",
            "|---|---|---|---|---|",
        ]
        for engine in ("local", "ray"):
            e = o[engine]
            lines.append(
                f"| {engine} | {e['overhead']['median']:.2f} s ({e['overhead']['min']:.2f} to {e['overhead']['max']:.2f}) | "
                f"{e['latency']['median']:.2f} s | {e['learn']['median']:.2f} s | {e['wall']['median']:.1f} s |"
            )
        lines.append("")
    if "simulated_grid" in data:
        g = data["simulated_grid"]
        lines += [
            f"Simulated grid: {g['jobs']} tiny jobs on an embedded Ray instance with {g['workers']} CPUs, "
            f"{g['killed_job_processes']} running job processes killed (SIGKILL) on the way:",
            "",
            "| records | distinct keys | lost | duplicates | failed jobs | failed attempts | wall | rerun finds |",
            "|---|---|---|---|---|---|---|---|",
            f"| {g['records']} | {g['distinct_keys']} | {g['lost']} | {g['duplicates']} | {g['failed_jobs']} | "
            f"{g['failed_attempts']} | {g['wall_s']:.0f} s | {g['records_after_rerun'] - g['records']} new, "
            f"{g['rerun_wall_s']:.0f} s |",
            "",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, measure, write ``<out>.json`` and ``<out>.md``."""
    parser = argparse.ArgumentParser(prog="python -m sb3_pfpn.benchmark.overhead", description=__doc__)
    parser.add_argument("--out", required=True, help="output stem (writes <out>.json and <out>.md)")
    parser.add_argument("--jobs", type=int, default=20, help="tiny jobs per engine and round for the overhead")
    parser.add_argument("--rounds", type=int, default=2, help="alternated rounds of the overhead measurement")
    parser.add_argument("--grid-jobs", type=int, default=200, help="jobs of the simulated grid (0: skip it)")
    parser.add_argument("--workers", type=int, default=2, help="CPUs of the simulated grid's Ray instance")
    parser.add_argument("--kills", type=int, default=5, help="job processes killed during the simulated grid")
    args = parser.parse_args(argv)
    info = machine_info()
    data: dict[str, Any] = {
        "command": "python -m sb3_pfpn.benchmark.overhead " + " ".join(argv if argv is not None else sys.argv[1:]),
        "machine": f"{info['cpu_model']} ({info['cpu_count']} cores), {info['platform']}, python {info['python']}",
        "date": info["date"],
        "load_before": os.getloadavg(),
        "args": vars(args),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    def write() -> None:
        data["load_after"] = os.getloadavg()
        out.with_suffix(".json").write_text(json.dumps(data, indent=2), encoding="utf-8")
        out.with_suffix(".md").write_text(_markdown(data), encoding="utf-8")

    with tempfile.TemporaryDirectory() as tmp:
        if args.jobs > 0:
            data["overhead"] = measure_overhead(args.jobs, args.rounds, Path(tmp))
            write()
            print(_markdown(data), flush=True)
        if args.grid_jobs > 0:
            data["simulated_grid"] = simulated_grid(args.grid_jobs, args.workers, args.kills, Path(tmp))
            write()
    print(_markdown(data))


if __name__ == "__main__":
    main()
