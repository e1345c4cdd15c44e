"""``scripts/compare_learning.py`` end to end on a tiny budget: the real script in a subprocess,
real PPO on Pendulum-v1, its records, table and plot, and a rerun that adds no duplicate."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "compare_learning.py"


def run(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, str(SCRIPT), "--timesteps", "1024", "--eval-freq", "512", "--eval-episodes", "1"]
    cmd += ["--seeds", "0", "--workers", "1", "--out-dir", str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)


def test_compare_learning_writes_records_table_and_plot_and_skips_done_runs(tmp_path: Path) -> None:
    done = run(tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    stem = tmp_path / "learning_ppo_Pendulum-v1"
    records = [json.loads(line) for line in stem.with_suffix(".jsonl").read_text().splitlines()]
    assert sorted(r["policy"] for r in records) == ["gaussian", "pfpn10"]
    for record in records:
        assert record["timesteps"] == 1024 and record["seed"] == 0
        curve = record["curve"]
        steps = [point["timesteps"] for point in curve]
        assert steps[0] == 0 and len(steps) >= 3 and steps == sorted(steps)  # step 0, then every 512 steps
        assert record["final_return"] == curve[-1]["mean_return"] < 0  # Pendulum's returns are negative
    table = stem.with_suffix(".md").read_text()
    assert "gaussian" in table and "pfpn10" in table
    assert stem.with_suffix(".png").stat().st_size > 0
    again = run(tmp_path)
    assert again.returncode == 0 and "0 jobs to run, 2 already in" in again.stdout
    assert len(stem.with_suffix(".jsonl").read_text().splitlines()) == 2


def test_compare_learning_refuses_a_temperature_without_sac(tmp_path: Path) -> None:
    refused = run(tmp_path, "--temperature", "0.5")
    assert refused.returncode != 0 and "--temperature is PFPN SAC's Gumbel-softmax temperature" in refused.stderr
