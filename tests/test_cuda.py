"""On CUDA the per-step acting path of a PFPN policy makes no device-to-host synchronisation.

Needs a GPU: skipped where none is available (this project's CI machines have none; run it on a
GPU machine with ``pytest tests/test_cuda.py``). The whole of a real ``learn()`` runs under
``torch.cuda.set_sync_debug_mode("warn")``; SB3's own syncs (``actions.cpu()``, ...) are expected,
and the test asserts that none is raised from the package's files.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch as th
from stable_baselines3 import PPO, SAC

import sb3_pfpn

PACKAGE = str(Path(sb3_pfpn.__file__).parent)

pytestmark = pytest.mark.skipif(not th.cuda.is_available(), reason="needs a CUDA GPU")


@pytest.mark.parametrize("algo", [PPO, SAC])
def test_acting_makes_no_host_sync_in_the_package(algo: type) -> None:
    kwargs = dict(n_steps=256, batch_size=64, n_epochs=1) if algo is PPO else dict(learning_starts=64, batch_size=64)
    model = algo("PFPNMlpPolicy", "Pendulum-v1", device="cuda", seed=0, policy_kwargs=dict(resample_interval=10**6), **kwargs)
    model.learn(300)  # warm-up: first allocations, one gradient phase
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        th.cuda.set_sync_debug_mode("warn")
        try:
            model.learn(512, reset_num_timesteps=False)
        finally:
            th.cuda.set_sync_debug_mode("default")
    ours = [w for w in caught if "synchroniz" in str(w.message) and w.filename.startswith(PACKAGE)]
    assert not ours, "\n".join(f"{w.filename}:{w.lineno}: {w.message}" for w in ours)
