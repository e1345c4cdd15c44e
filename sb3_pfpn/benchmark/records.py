"""The results file: JSONL records appended under a lock, read back strictly, and what a record says
about the machine.

A results file whose name ends in ``.gz`` (``quick.jsonl.gz``) is a series of gzip members, one
per appended record, which ``gzip -dc`` (and any gzip reader) decodes as one JSONL text. Long runs'
records keep every update's training statistics; compressed, they take about a quarter of the
space.

Every module that writes or reads benchmark records (the runner, the engines' driver, the lab's
studies) goes through these functions; none of them imports a training module.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import gzip
import json
import os
import platform
import shlex
import sys
import warnings
import zlib
from pathlib import Path
from typing import Any

__all__ = ["append_record", "command_line", "load_records", "machine_info", "results_stem"]


def command_line(executable: str = "python") -> str:
    """This process's command line as typed, ``-m`` module included: ``python -m sb3_pfpn.benchmark run ...``.

    Where ``sys.argv`` was replaced in-process (a script's ``main`` run by another program),
    ``sys.argv`` is the command line.

    :param executable: what stands for the interpreter (``sys.executable`` for the full path)
    """
    args, typed = sys.argv[1:], sys.orig_argv
    if not args or typed[-len(args) :] == args:
        return shlex.join([executable, *typed[1:]])
    return shlex.join([executable, *sys.argv])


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
        "command": command_line(sys.executable),
    }


def results_stem(path: str | Path) -> Path:
    """The results file without its ``.jsonl`` / ``.jsonl.gz`` ending: ``a/quick.jsonl.gz`` -> ``a/quick``.

    Reports, failures files and lock folders are named after it.
    """
    path = Path(path)
    name = path.name
    for ending in (".jsonl.gz", ".jsonl", ".gz"):
        if name.endswith(ending) and len(name) > len(ending):
            return path.with_name(name[: -len(ending)])
    return path.with_suffix("")


def _is_gzip(path: Path) -> bool:
    return path.name.endswith(".gz")


def _gzip_members(data: bytes, path: Path) -> tuple[bytes, int]:
    """The text of every complete gzip member of ``data``, and where the complete members end.

    Bytes after the last complete member are a member cut short (a writer killed mid-write).

    :raises ValueError: when a member is corrupt (not a cut-short last one)
    """
    out, pos = [], 0
    while pos < len(data):
        member = zlib.decompressobj(wbits=31)
        try:
            chunk = member.decompress(data[pos:])
        except zlib.error as error:
            raise ValueError(
                f"{path} is corrupt at byte {pos} ({error}); restore it from git or remove it (the file is left as it is)"
            ) from error
        if not member.eof:
            break
        out.append(chunk)
        pos = len(data) - len(member.unused_data)
    return b"".join(out), pos


def load_records(path: str | Path) -> list[dict[str, Any]]:
    """Every record of a JSONL results file (none if it does not exist).

    A last line without its newline that is not valid JSON is a write that was cut short (a
    writer killed mid-line): it is not a record, and is skipped with a warning;
    :func:`append_record` moves it to ``<results>.partial`` before it appends. In a ``.gz`` file the
    same holds for a last gzip member cut short.

    :param path: the results file (``.jsonl``, or ``.jsonl.gz``: gzip members)
    :raises ValueError: naming the line when another line is not valid JSON, or the byte where a gzip
        member is corrupt (a corrupt file is never rewritten)
    """
    path = Path(path)
    if not path.exists():
        return []
    records = []
    if _is_gzip(path):
        data = path.read_bytes()
        decoded, end = _gzip_members(data, path)
        if end < len(data):
            warnings.warn(
                f"{path}: the last {len(data) - end} bytes are a record cut short (an incomplete gzip member); "
                f"skipped, and moved to {path}.partial at the next append",
                stacklevel=2,
            )
        text = decoded.decode("utf-8")
    else:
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
    written is lost. A ``.gz`` path gets the line as one new gzip member (a cut-short last member
    is set aside the same way).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = (json.dumps(record) + "\n").encode("utf-8")
    with path.open("a+b") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            if _is_gzip(path):
                _set_aside_partial_member(f, path)
                f.write(gzip.compress(line, mtime=0))
            else:
                _set_aside_partial_line(f, path)
                f.write(line)
            f.flush()
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _set_aside_partial_member(f: Any, path: Path) -> None:
    """Move a cut-short last gzip member of the open (locked) file ``f`` to ``<path>.partial``."""
    f.seek(0)
    data = f.read()
    _, end = _gzip_members(data, path)
    if end == len(data):
        return
    with open(f"{path}.partial", "ab") as partial:
        partial.write(data[end:])
    f.truncate(end)
    f.seek(end)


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
