"""Shared fixtures. Tests run on real SB3 algorithms and real gymnasium/PyBullet envs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable

import pytest
import torch as th

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    """One torch thread per test process (xdist runs two processes on two cores)."""
    th.set_num_threads(1)


def run_fresh(code: str, *args: str) -> dict:
    """Run ``code`` in a fresh interpreter (nothing imported yet) and parse the JSON of its last line.

    :param code: Python source that prints one JSON object as its last line
    :param args: its ``sys.argv[1:]``
    :return: the parsed object
    """
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture
def fresh_python() -> Callable[..., dict]:
    """:func:`run_fresh`, for the save/load tests."""
    return run_fresh
