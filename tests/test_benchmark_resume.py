"""Resumable benchmark jobs: the checkpoint round trip, and a job SIGKILLed mid-run that continues."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_pfpn.benchmark import Job, load_records
from sb3_pfpn.benchmark.checkpoint import Checkpoint, restore_rng
from sb3_pfpn.benchmark.run import _resume_model, build_model, run_job

# PPO on Pendulum, 8 envs x 256 steps with VecNormalize (the benchmark protocol): a rollout is 2048 steps
JOB = Job("ppo", "pfpn", "Pendulum-v1", 0, 6144, eval_freq=2048, eval_episodes=1)


def test_checkpoint_restores_the_model_optimizer_statistics_and_rng(tmp_path: Path) -> None:
    model, _ = build_model(JOB)
    model.learn(2048)
    checkpoint = Checkpoint(tmp_path / "job", JOB.key)
    checkpoint.save(model, {"curve": [{"timesteps": 0, "mean_return": -1.0}]})
    after_save = th.rand(3), np.random.rand(2)
    restore_rng(checkpoint.rng())
    np.testing.assert_array_equal(th.rand(3).numpy(), after_save[0].numpy())
    np.testing.assert_array_equal(np.random.rand(2), after_save[1])
    assert checkpoint.exists() and checkpoint.state()["num_timesteps"] == 2048 == model.num_timesteps
    resumed, _ = _resume_model(JOB, checkpoint, 2048, None, "cpu")
    assert resumed.num_timesteps == 2048
    for (name, saved), loaded in zip(model.policy.state_dict().items(), resumed.policy.state_dict().values(), strict=True):
        assert th.equal(saved, loaded), name
    saved_moments = model.policy.optimizer.state_dict()["state"]
    loaded_moments = resumed.policy.optimizer.state_dict()["state"]
    assert saved_moments.keys() == loaded_moments.keys() and saved_moments
    for index, entry in saved_moments.items():
        assert th.equal(entry["exp_avg_sq"], loaded_moments[index]["exp_avg_sq"])
    np.testing.assert_array_equal(model.get_env().obs_rms.mean, resumed.get_env().obs_rms.mean)  # type: ignore[union-attr]
    # a folder never resumes another job
    with pytest.raises(ValueError, match="belongs to job"):
        Checkpoint(tmp_path / "job", "another/key").state()


def test_a_killed_job_resumes_from_its_checkpoint(tmp_path: Path) -> None:
    """SIGKILL a job process after its first checkpoint; the job started again continues from it
    (the curve and statistics so far kept, the budget counted from the checkpoint) and its record
    says where it resumed."""
    results, folder = tmp_path / "r.jsonl", tmp_path / "checkpoints"
    command = JOB.command(str(results), checkpoint_dir=str(folder), checkpoint_freq="2048")
    process = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    state = folder / JOB.key.replace("/", "_") / "current" / "state.json"
    deadline = time.monotonic() + 180
    while not state.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the job finished before it could be killed"
    assert load_records(results) == []
    saved = json.loads(state.read_text(encoding="utf-8"))
    assert saved["num_timesteps"] in (2048, 4096)
    record = run_job(JOB, checkpoint_dir=folder, checkpoint_freq=2048)
    assert record["resumed_from"] == [saved["num_timesteps"]]
    steps = [p["timesteps"] for p in record["curve"]]
    assert steps == [0, 2048, 4096, 6144]  # each point once: the kept ones and the resumed run's
    assert record["curve"][: len(saved["curve"])] == saved["curve"]
    updates = [u["timesteps"] for u in record["train_stats"]]
    assert updates == sorted(set(updates)) and updates[: len(saved["train_stats"])] == [
        u["timesteps"] for u in saved["train_stats"]
    ]
    assert record["wall_s"] > saved["wall_s"]
    assert "loc_displacement" in record["train_stats"][-1] and "top_weight_share" in record["train_stats"][-1]
