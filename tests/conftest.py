"""Shared fixtures. Tests run on real SB3 algorithms and real gymnasium/PyBullet envs."""

from __future__ import annotations

import os

import pytest
import torch as th

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    """One torch thread per test process (xdist runs two processes on two cores)."""
    th.set_num_threads(1)
