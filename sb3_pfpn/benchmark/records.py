"""The results file: JSONL records appended under a lock, read back strictly, and what a record says
about the machine.

Every module that writes or reads benchmark records (the runner, the engines' driver, the lab's
studies) goes through these functions; none of them imports a training module.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import json
import os
import platform
import shlex
import sys
import warnings
from pathlib import Path
from typing import Any

__all__ = ["append_record", "load_records", "machine_info"]


def machine_info() -> dict[str, Any]:
    """CPU model and count, versions, the UTC date and the command line."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import gymnasium as gym
    import stable_baselines3
    import torch as th

    import sb3_pfpn

    return {
        "cpu_model": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": th.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gym.__version__,
        "sb3_pfpn": sb3_pfpn.__version__,
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "command": shlex.join([sys.executable, *sys.argv]),
    }


def load_records(path: str | Path) -> list[dict[str, Any]]:
    """Every record of a JSONL results file (none if it does not exist).

    A last line without its newline that is not valid JSON is a write that was cut short (a
    writer killed mid-line): it is not a record, and is skipped with a warning;
    :func:`append_record` moves it to ``<results>.partial`` before it appends.

    :param path: the results file
    :raises ValueError: naming the line when another line is not valid JSON (a corrupt file is never rewritten)
    """
    path = Path(path)
    if not path.exists():
        return []
    records = []
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as error:
            if number == len(lines) and not text.endswith("\n"):
                warnings.warn(
                    f"{path}:{number} is a record cut short (no newline, not valid JSON); skipped, and moved to "
                    f"{path}.partial at the next append",
                    stacklevel=2,
                )
                continue
            raise ValueError(
                f"{path}:{number} is not valid JSON ({error.msg}); fix or remove that line (the file is left as it is)"
            ) from error
    return records


def append_record(path: str | Path, record: dict[str, Any]) -> None:
    """Append one JSON line under an exclusive lock (safe for concurrent writers).

    A last line cut short by a writer that was killed (no newline at the end of the file) is
    first moved to ``<path>.partial``, so the new record starts a line of its own and nothing
    written is lost.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a+b") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            _set_aside_partial_line(f, path)
            f.write((json.dumps(record) + "\n").encode("utf-8"))
            f.flush()
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _set_aside_partial_line(f: Any, path: Path) -> None:
    """Move an unterminated last line of the open (locked) file ``f`` to ``<path>.partial``."""
    size = f.seek(0, os.SEEK_END)
    if size == 0:
        return
    f.seek(size - 1)
    if f.read(1) == b"\n":
        return
    f.seek(0)
    data = f.read()
    start = data.rfind(b"\n") + 1
    with open(f"{path}.partial", "ab") as partial:
        partial.write(data[start:] + b"\n")
    f.truncate(start)
    f.seek(start)
