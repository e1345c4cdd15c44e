"""``scripts/dpg_standard_tasks.py``: the step-size grid, skipping finished jobs, divergence, best-config selection.

One real sweep (COPDAC-Q, 2 configs x 1 seed x 300 steps on Pendulum-v1, one of them diverging) and
hand-made records for the selection rule and the old record format.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
sys.path.insert(0, str(SCRIPTS))
import dpg_standard_tasks as tasks  # noqa: E402

ENV = "Pendulum-v1"
GOOD = {"alpha_theta": 1e-3, "alpha_w": 1e-2, "alpha_v": 1e-2, "noise_std": 0.1}


def record(config: dict[str, float], seed: int, auc: float | None, algo: str = "copdac_q") -> dict[str, Any]:
    """A hand-made record (``auc=None``: diverged)."""
    return {
        "policy": algo,
        "env": ENV,
        "config": config,
        "seed": seed,
        "timesteps": 1000,
        "eval_freq": 500,
        "eval_episodes": 1,
        "diverged": auc is None,
        "final_return": auc,
        "auc": auc,
    }


def test_sweep_records_configs_skips_done_jobs_and_survives_divergence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """2 COPDAC-Q configs (alpha_w = alpha_v = 1e6 diverges) and 1 A2C config -> 3 records; a rerun runs nothing."""
    argv = [
        "--envs", ENV, "--algos", "copdac_q", "a2c", "--seeds", "0", "--alpha-w", "1e-2", "1e6",
        "--timesteps", "300", "--eval-freq", "150", "--eval-episodes", "1", "--workers", "1", "--out-dir", str(tmp_path),
    ]  # fmt: skip
    tasks.main(argv)
    jsonl = tmp_path / "dpg_tasks.jsonl"
    lines = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert [r["config"] for r in lines if r["policy"] == "a2c"] == [{"learning_rate": 1e-3}]
    records = {r["config"]["alpha_w"]: r for r in lines if r["policy"] == "copdac_q"}
    assert sorted(records) == [1e-2, 1e6]
    assert records[1e-2]["config"] == GOOD  # alpha_v follows alpha_w
    assert records[1e6]["config"]["alpha_v"] == 1e6
    assert not records[1e-2]["diverged"] and math.isfinite(records[1e-2]["auc"])
    assert records[1e6]["diverged"] and records[1e6]["auc"] is None and "diverged" in records[1e6]["error"]
    assert records[1e-2]["eval_episodes"] == 1 and records[1e-2]["wall_s"] > 0
    table = (tmp_path / "dpg_tasks.md").read_text()
    assert "alpha_w=1e+06 alpha_v=1e+06 noise_std=0.1 | [0] | 1 | diverged |" in table  # listed, last
    assert table.index("alpha_w=0.01 alpha_v=0.01") < table.index("alpha_w=1e+06")  # the best config is the stable one
    assert (tmp_path / "dpg_tasks_Pendulum-v1.png").exists()
    capsys.readouterr()
    tasks.main(argv)
    assert "0 jobs to run" in capsys.readouterr().out
    assert len(jsonl.read_text().splitlines()) == 3
    # --report-seeds: the best config of each algorithm (not the diverged one) is rerun on seed 1, and reported there.
    tasks.main([*argv, "--report-seeds", "1"])
    assert "2 jobs to run" in capsys.readouterr().out
    new = [json.loads(line) for line in jsonl.read_text().splitlines()][3:]
    assert sorted((r["policy"], r["seed"]) for r in new) == [("a2c", 1), ("copdac_q", 1)]
    assert next(r for r in new if r["policy"] == "copdac_q")["config"] == GOOD
    assert "reported on the other seeds [1]" in (tmp_path / "dpg_tasks.md").read_text()


def test_best_config_has_best_mean_auc_and_diverged_ranks_last() -> None:
    """Mean AUC over the selection seeds decides; a config with one diverged seed is worst despite its other AUC."""
    a, b, c = (dict(GOOD, alpha_theta=x) for x in (1e-3, 1e-2, 1e-1))
    runs = [record(a, 0, -10.0), record(a, 1, -30.0), record(b, 0, -15.0), record(b, 1, -16.0)]
    runs += [record(c, 0, 100.0), record(c, 1, None)]
    ranking = tasks.rank_configs(runs, ENV, "copdac_q", [0, 1])
    assert [row["config"] for row in ranking] == [b, a, c]
    assert ranking[0]["auc_mean"] == pytest.approx(-15.5) and ranking[-1]["n_diverged"] == 1
    # Selected on seed 0 alone, c wins; reported on seed 1, its record there (diverged) is what is returned.
    best, reported = tasks.best_runs(runs, ENV, "copdac_q", [0], [1])
    assert best is not None and best["config"] == c and [(r["seed"], r["diverged"]) for r in reported] == [(1, True)]
    # A config not run on every selection seed ranks after the complete ones, but before a diverged one.
    d = dict(GOOD, alpha_theta=1.0)
    ranking = tasks.rank_configs([*runs, record(d, 0, 0.0)], ENV, "copdac_q", [0, 1])
    assert [row["config"] for row in ranking] == [b, a, d, c]


def test_old_records_read_as_the_default_config() -> None:
    """A record from before the grid (no config, eval_episodes only in the command) is the default config's job."""
    old = {
        "policy": "a2c",
        "env": ENV,
        "seed": 2,
        "timesteps": 30000,
        "eval_freq": 10000,
        "final_return": -1.0,
        "auc": -2.0,
        "machine": {"command": "python scripts/dpg_standard_tasks.py --seeds 0 1 2 --eval-episodes 3"},
    }
    r = tasks.normalize_record(old)
    assert r["config"] == {"learning_rate": 1e-3} and r["eval_episodes"] == 3 and not r["diverged"]
    args = tasks.parse_args([])
    assert tasks.grid("a2c", args) == [r["config"]] and tasks.grid("copdac_q", args) == [GOOD]
    assert tasks.record_key(r) == tasks.job_key("a2c", ENV, tasks.grid("a2c", args)[0], 2, 30000, 10000, 3)
    assert tasks.normalize_record(dict(old, machine={"command": "python x.py"}))["eval_episodes"] == 5
