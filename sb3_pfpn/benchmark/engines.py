"""Engines that run a grid of benchmark jobs: local processes, or tasks on a Ray cluster.

Both engines are driven by one loop on the driver (the process that runs ``python -m
sb3_pfpn.benchmark run``):

- jobs whose key is already in the results file are skipped, and a key listed twice runs once;
- at most ``workers`` jobs are in flight (the Ray engine's default: as many as the cluster's
  CPUs, and GPUs if asked for, hold at ``cpus_per_job``/``gpus_per_job`` each);
- a job that raises is recorded in the failures file ``<results stem>.failures.jsonl`` with its
  error and traceback, and tried again up to ``retries`` times; its key goes to the list of
  failed jobs only when every attempt failed;
- a progress bar (tqdm) shows jobs done, running and failed, with an ETA.

In both engines only the driver appends to the results file. ``local`` runs each job as its own
process on this machine (``python -m sb3_pfpn.benchmark job --record-out <log_dir>/<key>.record.json``),
which writes its record to that file; the driver appends it to the results and removes it. A job
process watches its driver and exits within a second when the driver dies (even by SIGKILL), and
holds a lock on its key while it runs, so a restarted driver never runs a job twice at once; a
record a job finished while its driver was down is appended by the next driver without a rerun.
``ray`` runs each job as a Ray task (``ray.remote`` with ``num_cpus``/``num_gpus``) that *returns*
its record, so the machines need no shared file system. A task whose worker process or
node dies is rescheduled by Ray itself (``max_retries``, ``SYSTEM_RETRIES`` times, Ray's
convention for system failures); the driver appends a key once, however often a result for it
arrives.
"""

from __future__ import annotations

import concurrent.futures as cf
import datetime as dt
import math
import os
import shlex
import socket
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Hashable, Iterable
from pathlib import Path
from typing import Any

from sb3_pfpn.benchmark.grid import Job
from sb3_pfpn.benchmark.records import append_record, load_records, results_stem

__all__ = [
    "DRIVER_PID_ENV",
    "ENGINES",
    "RAY_INSTALL",
    "SYSTEM_RETRIES",
    "attempt_job",
    "failures_path",
    "import_ray",
    "lock_key",
    "read_record",
    "record_path",
    "run_grid",
    "watch_driver",
]

#: The engines of :func:`run_grid`.
ENGINES = ("local", "ray")
#: Ray's ``max_retries`` of a job task: reruns after its worker process or node died (Ray's default is 3).
SYSTEM_RETRIES = 3
#: What to install for ``--engine ray``.
RAY_INSTALL = "pip install 'sb3-pfpn[cluster]'  (or: pip install 'ray[client]')"

Outcome = dict[str, Any]


def import_ray() -> Any:
    """Import Ray, or fail at once with the install command.

    :return: the ``ray`` module
    :raises ImportError: when Ray is not installed
    """
    try:
        import ray
    except ImportError as error:
        raise ImportError(f"--engine ray needs Ray, which is not installed: {RAY_INSTALL}") from error
    return ray


def failures_path(results: str | Path) -> Path:
    """The failures file next to a results file: ``quick.jsonl`` (or ``.jsonl.gz``) -> ``quick.failures.jsonl``."""
    stem = results_stem(results)
    return stem.with_name(stem.name + ".failures.jsonl")


def attempt_job(
    job: Job,
    save_dir: str | None,
    tensorboard_log: str | None,
    threads: int,
    device: str,
    command: str,
    checkpoint_dir: str | None = None,
    checkpoint_freq: int = 100_000,
    runner: Callable[..., dict[str, Any]] | None = None,
) -> Outcome:
    """Run one job and return its outcome instead of raising (the body of a Ray task).

    :param job: the job
    :param save_dir: passed to :func:`~sb3_pfpn.benchmark.run.run_job` (a folder on the worker's machine)
    :param tensorboard_log: passed to :func:`~sb3_pfpn.benchmark.run.run_job`
    :param threads: torch threads (the CPUs the task was given)
    :param device: torch device (``cuda`` when the task was given a GPU)
    :param command: the command line that runs this job alone, stored as the record's ``machine.command``
    :param checkpoint_dir: passed to :func:`~sb3_pfpn.benchmark.run.run_job` (resumable runs)
    :param checkpoint_freq: passed to :func:`~sb3_pfpn.benchmark.run.run_job`
    :param runner: what trains the job: :func:`~sb3_pfpn.benchmark.run.run_job` (the engines sit
        below the runner and are handed it, so the two modules do not import each other)
    :return: ``{"ok": True, "record": ...}`` or ``{"ok": False, "error": ..., "traceback": ...}``,
        with ``host`` and ``wall_s``
    """
    start = time.perf_counter()
    host = socket.gethostname()
    if runner is None:
        raise ValueError("attempt_job needs runner= (sb3_pfpn.benchmark.run.run_job; run_jobs passes it)")
    try:
        record = runner(
            job,
            save_dir=save_dir,
            tensorboard_log=tensorboard_log,
            threads=threads,
            device=device,
            checkpoint_dir=checkpoint_dir,
            checkpoint_freq=checkpoint_freq,
        )
    except Exception as error:
        tb = traceback.format_exc()
        return {
            "ok": False,
            "error": f"{type(error).__name__}: {error}",
            "traceback": tb,
            "host": host,
            "wall_s": time.perf_counter() - start,
        }
    record["machine"]["command"] = command
    return {"ok": True, "record": record, "host": host, "wall_s": time.perf_counter() - start}


class _Progress:
    """The tqdm bar (done / running / failed, ETA) and one printed line per finished attempt."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        from tqdm import tqdm  # type: ignore[import-untyped]

        self.total, self.done, self.running, self.failed, self.left_queue = total, 0, 0, 0, 0
        self.start = time.perf_counter()
        self.bar = tqdm(total=total, unit="job", disable=None if enabled is None else not enabled, dynamic_ncols=True)
        self._refresh()

    def _refresh(self) -> None:
        self.bar.set_postfix(done=self.done, running=self.running, failed=self.failed, refresh=True)

    def started(self) -> None:
        self.running += 1
        self._refresh()

    def finished(self, key: str, status: str, final: bool) -> None:
        """One attempt ended; ``final`` when the job leaves the queue (done, or failed for good)."""
        self.running -= 1
        if final:
            self.left_queue += 1
            self.bar.update(1)
        self._refresh()
        finished = self.left_queue
        elapsed = time.perf_counter() - self.start
        eta = f"{elapsed / finished * (self.total - finished) / 60:.1f} min" if finished else "unknown"
        line = f"[{finished}/{self.total}] {key}: {status}; {elapsed / 60:.1f} min, ETA {eta}"
        self.bar.write(line, file=sys.stdout)
        sys.stdout.flush()

    def close(self) -> None:
        self.bar.close()


class _Driver:
    """What the driver knows: finished keys, attempts, failures; it alone writes the files."""

    def __init__(self, results: Path, done: set[str], retries: int, engine: str, progress: _Progress) -> None:
        self.results, self.done, self.retries, self.engine, self.progress = results, done, retries, engine, progress
        self.attempts: dict[str, int] = {}
        self.failed: list[str] = []
        self.duplicates = 0
        self.submitted: dict[str, float] = {}
        self.latency: dict[str, float] = {}

    def handle(self, job: Job, outcome: Outcome) -> bool:
        """Record one attempt's outcome; return whether to try the job again."""
        if outcome["ok"]:
            if job.key in self.done:  # a second result for a finished key: never appended twice
                self.duplicates += 1
                self.progress.finished(job.key, "duplicate result ignored", final=False)
                return False
            if outcome.get("record") is not None:
                append_record(self.results, outcome["record"])
            if outcome.get("record_file") is not None:  # the local job's hand-over file, now in the results
                Path(outcome["record_file"]).unlink(missing_ok=True)
            self.done.add(job.key)
            self.latency[job.key] = time.perf_counter() - self.submitted[job.key]
            self.progress.done += 1
            self.progress.finished(job.key, "ok", final=True)
            return False
        attempt = self.attempts[job.key] = self.attempts.get(job.key, 0) + 1
        append_record(
            failures_path(self.results),
            {
                "key": job.key,
                "job": job.to_dict(),
                "attempt": attempt,
                "error": outcome["error"],
                "traceback": outcome["traceback"],
                "engine": self.engine,
                "host": outcome.get("host"),
                "wall_s": outcome.get("wall_s"),
                "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            },
        )
        retry = attempt <= self.retries
        if not retry:
            self.failed.append(job.key)
            self.progress.failed += 1
        status = f"FAILED attempt {attempt}/{self.retries + 1} ({outcome['error']})" + ("; retrying" if retry else "")
        self.progress.finished(job.key, status, final=not retry)
        return retry


def _drive(
    todo: list[Job],
    driver: _Driver,
    submit: Callable[[Job], Hashable],
    wait: Callable[[list[Hashable]], Iterable[tuple[Hashable, Outcome]]],
    capacity: Callable[[], int],
    in_flight: dict[Hashable, Job],
) -> None:
    """Keep ``capacity()`` jobs in ``in_flight`` until every job is done or has failed its last attempt."""
    pending = deque(todo)
    while pending or in_flight:
        while pending and len(in_flight) < max(1, capacity()):
            job = pending.popleft()
            if job.key in driver.done:
                continue
            driver.submitted[job.key] = time.perf_counter()
            in_flight[submit(job)] = job
            driver.progress.started()
        for handle, outcome in wait(list(in_flight)):
            job = in_flight.pop(handle)
            if driver.handle(job, outcome):
                pending.append(job)


#: The environment variable through which a local job process learns its driver's pid (it exits when the driver dies).
DRIVER_PID_ENV = "SB3_PFPN_DRIVER_PID"


def record_path(log_dir: Path, job: Job) -> Path:
    """Where the local engine's job process writes its record for the driver: ``<log_dir>/<key>.record.json``."""
    return log_dir / (job.key.replace("/", "_") + ".record.json")


def read_record(path: Path, key: str) -> dict[str, Any] | None:
    """The finished record a job process left at ``path`` for ``key``, or None (no file, a partial or another job's)."""
    import json

    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and record.get("key") == key else None


def watch_driver(interval: float = 0.5) -> None:
    """In a local job process: exit as soon as the driver that started it is gone.

    Does nothing unless the environment variable ``SB3_PFPN_DRIVER_PID`` names the driver. A daemon thread compares the
    parent pid with it every ``interval`` seconds; once the driver has died (SIGKILL included) the
    process exits at once, so a restarted driver never finds the old job still running (a
    resumable job continues from its last checkpoint).
    """
    import threading

    driver = os.environ.get(DRIVER_PID_ENV)
    if not driver:
        return

    def watch() -> None:
        while True:
            if os.getppid() != int(driver):
                os._exit(75)  # EX_TEMPFAIL: stopped because the driver is gone
            time.sleep(interval)

    threading.Thread(target=watch, name="sb3-pfpn-driver-watch", daemon=True).start()


def lock_key(results: str | Path, key: str) -> Any:
    """Hold an exclusive lock on a job's key while it runs: a second process for the key waits here.

    :param results: the results file (the locks live in ``<results stem>.locks/``)
    :param key: the job's key
    :return: the open lock file (the lock is held until it is closed or the process exits)
    """
    import fcntl

    stem = results_stem(results)
    folder = stem.with_name(stem.name + ".locks")
    folder.mkdir(parents=True, exist_ok=True)
    handle = (folder / (key.replace("/", "_") + ".lock")).open("w", encoding="utf-8")
    fcntl.flock(handle, fcntl.LOCK_EX)
    return handle


def _log_outcome(code: int, log: Path) -> Outcome:
    """A failed job process's outcome from its exit code and the end of its log."""
    text = log.read_text(encoding="utf-8", errors="replace") if log.exists() else ""
    start = text.rfind("Traceback (most recent call last):")
    tb = text[start:] if start >= 0 else "\n".join(text.splitlines()[-20:])
    last = [line for line in tb.splitlines() if line.strip()]
    error = last[-1] if start >= 0 and last else (f"killed by signal {-code}" if code < 0 else f"exit code {code}")
    return {"ok": False, "error": error, "traceback": tb, "host": socket.gethostname()}


def _run_local(
    todo: list[Job],
    driver: _Driver,
    workers: int,
    threads: int,
    device: str,
    options: dict[str, str | None],
    log_dir: Path,
) -> None:
    """Each job as ``python -m sb3_pfpn.benchmark job --record-out ...``, ``workers`` at a time.

    The job process writes its record to :func:`record_path`; this driver appends it to the
    results (it alone writes there) and removes the file. When the driver stops (Ctrl-C,
    SIGTERM) the job processes in flight are terminated; when it is killed outright they see it
    gone and exit (``SB3_PFPN_DRIVER_PID``), and a job's lock on its key keeps a restarted driver's
    process for it waiting until the old one has exited.
    """
    import subprocess

    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    env[DRIVER_PID_ENV] = str(os.getpid())
    processes: set[subprocess.Popen] = set()

    def launch(job: Job) -> Outcome:
        log = log_dir / (job.key.replace("/", "_") + ".log")
        out = record_path(log_dir, job)
        finished = read_record(out, job.key)  # a job that finished while no driver was there to append it
        if finished is not None:
            return {"ok": True, "record": finished, "record_file": out}
        out.unlink(missing_ok=True)
        attempt = driver.attempts.get(job.key, 0) + 1
        with log.open("w" if attempt == 1 else "a", encoding="utf-8") as f:
            if attempt > 1:
                f.write(f"\n===== attempt {attempt} =====\n")
                f.flush()
            command = job.command(str(driver.results), threads=str(threads), device=device, record_out=str(out), **options)
            process = subprocess.Popen(command, stdout=f, stderr=subprocess.STDOUT, env=env)
            processes.add(process)
            code = process.wait()
            processes.discard(process)
        if code != 0:
            return _log_outcome(code, log)
        record = read_record(out, job.key)
        if record is None:  # exit code 0 without a record: the key was already in the results
            return {"ok": True, "record": None}
        return {"ok": True, "record": record, "record_file": out}

    with cf.ThreadPoolExecutor(max_workers=workers) as pool:

        def wait(futures: list[Hashable]) -> list[tuple[Hashable, Outcome]]:
            finished, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)  # type: ignore[arg-type]
            return [(f, f.result()) for f in finished]

        try:
            _drive(todo, driver, lambda job: pool.submit(launch, job), wait, lambda: workers, {})
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            for process in list(processes):
                process.terminate()
            raise


def _run_ray(
    todo: list[Job],
    driver: _Driver,
    workers: int | None,
    cpus_per_job: float,
    gpus_per_job: float,
    address: str | None,
    runtime_env: dict[str, Any] | None,
    options: dict[str, str | None],
    runner: Callable[..., dict[str, Any]] | None,
) -> None:
    """Each job as a Ray task that returns its outcome; the driver appends the records."""
    if runner is None:
        raise ValueError("the Ray engine needs runner= (sb3_pfpn.benchmark.run.run_job; run_jobs passes it)")
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"runtime_env": runtime_env}
        if address:
            kwargs["address"] = address
        embedded = not address and not os.environ.get("RAY_ADDRESS")  # a local instance of this driver
        if embedded:  # "local": a new instance, even where `ray start` runs on this machine
            kwargs["address"], kwargs["include_dashboard"] = "local", False
            if workers:
                kwargs["num_cpus"] = math.ceil(workers * cpus_per_job)
        if not (address or "").startswith("ray://"):
            kwargs["log_to_driver"] = False  # the bar stays readable; errors come back with the outcome
        ray.init(**kwargs)
        gpus = ray.cluster_resources().get("GPU", 0.0)
        if embedded and gpus_per_job > gpus:  # an embedded instance never grows
            ray.shutdown()
            raise ValueError(f"gpus_per_job={gpus_per_job} but this machine's Ray instance has {gpus:g} GPU(s)")
    task = ray.remote(attempt_job).options(
        num_cpus=cpus_per_job, num_gpus=gpus_per_job, max_retries=SYSTEM_RETRIES, retry_exceptions=False, name="sb3_pfpn_job"
    )
    threads = max(1, int(cpus_per_job))
    device = "cuda" if gpus_per_job > 0 else "cpu"

    def submit(job: Job) -> Hashable:
        command = shlex.join(job.command(str(driver.results), python="python", threads=str(threads), device=device, **options))
        checkpoint_dir, freq = options.get("checkpoint_dir"), options.get("checkpoint_freq")
        return task.remote(
            job,
            options.get("save_dir"),
            options.get("tensorboard"),
            threads,
            device,
            command,
            checkpoint_dir,
            int(freq) if freq is not None else 100_000,
            runner,
        )

    def wait(refs: list[Hashable]) -> list[tuple[Hashable, Outcome]]:
        ready, _ = ray.wait(refs, num_returns=1)
        outcomes = []
        for ref in ready:
            try:
                outcomes.append((ref, ray.get(ref)))
            except ray.exceptions.RayError as error:  # the worker or its node died more than max_retries times
                outcomes.append(
                    (
                        ref,
                        {
                            "ok": False,
                            "error": f"{type(error).__name__}: {str(error).splitlines()[0]}",
                            "traceback": str(error),
                        },
                    )
                )
        return outcomes

    def capacity() -> int:
        if workers:
            return workers
        resources = ray.cluster_resources()
        fits = resources.get("CPU", 0.0) / cpus_per_job if cpus_per_job > 0 else math.inf
        if gpus_per_job > 0:
            fits = min(fits, resources.get("GPU", 0.0) / gpus_per_job)
        return max(1, int(fits)) if math.isfinite(fits) else len(todo)

    in_flight: dict[Hashable, Job] = {}
    try:
        _drive(todo, driver, submit, wait, capacity, in_flight)
    except BaseException:
        for ref in in_flight:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def run_grid(
    jobs: list[Job],
    results: str | Path,
    engine: str = "local",
    workers: int | None = 2,
    cpus_per_job: float = 1,
    gpus_per_job: float = 0,
    retries: int = 0,
    address: str | None = None,
    runtime_env: dict[str, Any] | None = None,
    save_dir: str | None = None,
    tensorboard_log: str | None = None,
    log_dir: str | Path | None = None,
    progress: bool | None = None,
    checkpoint_dir: str | None = None,
    checkpoint_freq: int = 100_000,
    runner: Callable[..., dict[str, Any]] | None = None,
    latency: dict[str, float] | None = None,
) -> list[str]:
    """Run the jobs not yet in ``results`` on an engine.

    :param jobs: the grid (a key listed twice runs once)
    :param results: the JSONL results file
    :param engine: ``local`` (processes on this machine) or ``ray``
    :param workers: jobs in flight at once; ``None``: 2 locally, the cluster's capacity on Ray (and
        the size of an embedded Ray instance, ``workers * cpus_per_job`` CPUs, when given)
    :param cpus_per_job: CPUs per job (Ray's ``num_cpus``; torch threads ``max(1, int(cpus_per_job))``)
    :param gpus_per_job: GPUs per job (Ray's ``num_gpus``, fractions allowed); above 0 the model is on ``cuda``
    :param retries: further attempts of a job that raised (each failed attempt is in the failures file)
    :param address: Ray only: empty or None starts an embedded local instance (unless ``RAY_ADDRESS``
        is set); ``auto`` joins the cluster of ``ray start`` on this machine; ``ray://host:10001``
        connects through Ray Client
    :param runtime_env: Ray only: the job's ``runtime_env`` (e.g. ``{"pip": ["sb3-pfpn[bench,zoo]"]}``)
    :param save_dir: passed to every job (a folder on the machine that runs it)
    :param tensorboard_log: passed to every job
    :param log_dir: local only: job output in ``<log_dir>/<key>.log`` (default: ``logs`` next to ``results``)
    :param progress: show the tqdm bar (None: only on a terminal)
    :param checkpoint_dir: passed to every job: a resumable checkpoint per job under this folder
        (on the machine that runs it), so a job started again continues where it stopped
    :param checkpoint_freq: env steps between a job's checkpoints
    :param runner: Ray only: what a task trains a job with, :func:`~sb3_pfpn.benchmark.run.run_job`
        (:func:`~sb3_pfpn.benchmark.run.run_jobs` passes it; the local engine runs ``python -m
        sb3_pfpn.benchmark job`` processes instead)
    :param latency: if given, filled with key -> seconds from the job's (last) submission to its
        record on the driver (what the engine's overhead is measured from)
    :return: the keys of the jobs that failed every attempt
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose from {list(ENGINES)}")
    if engine == "ray":
        import_ray()
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if cpus_per_job <= 0 or gpus_per_job < 0:
        raise ValueError(f"cpus_per_job must be > 0 and gpus_per_job >= 0, got {cpus_per_job} and {gpus_per_job}")
    if engine == "local" and cpus_per_job != int(cpus_per_job):
        raise ValueError(f"the local engine runs a job on whole CPUs; got cpus_per_job={cpus_per_job}")
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    results = Path(results)
    done = {str(r["key"]) for r in load_records(results) if "key" in r}
    todo = list({job.key: job for job in jobs if job.key not in done}.values())
    print(f"{len(todo)} jobs to run, {len(jobs) - len(todo)} already in {results}", flush=True)
    options = {
        "save_dir": save_dir,
        "tensorboard": tensorboard_log,
        "checkpoint_dir": checkpoint_dir,
        "checkpoint_freq": None if checkpoint_dir is None else str(checkpoint_freq),
    }
    bar = _Progress(len(todo), progress)
    driver = _Driver(results, done, retries, engine, bar)
    try:
        if engine == "local":
            log_dir = Path(log_dir) if log_dir is not None else results.parent / "logs"
            device = "cuda" if gpus_per_job > 0 else "cpu"
            _run_local(todo, driver, workers or 2, int(cpus_per_job), device, options, log_dir)
        else:
            _run_ray(todo, driver, workers, cpus_per_job, gpus_per_job, address, runtime_env, options, runner)
    finally:
        bar.close()
        if latency is not None:
            latency.update(driver.latency)
    return driver.failed
