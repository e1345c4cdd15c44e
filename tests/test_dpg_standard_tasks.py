"""The ``standard_tasks`` study (section 5.2 protocol): both phases, skipping finished jobs, the selection rule."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from sb3_pfpn.benchmark.run import load_records
from sb3_pfpn.experiments.dpg_paper import standard_tasks as tasks
from sb3_pfpn.experiments.dpg_paper.standard_tasks import best_config, summary_rows

ENV = "sb3_pfpn/PuddleWorld-v0"


def record(method: str, config: dict[str, float], seed: int, auc: float | None) -> dict[str, Any]:
    """A hand-made record (``auc=None``: diverged)."""
    return {"method": method, "env": ENV, "config": config, "seed": seed, "diverged": auc is None, "auc": auc}


def test_selection_prefers_configs_without_divergence_and_needs_every_seed() -> None:
    a, b, c = {"alpha_theta": 1.0}, {"alpha_theta": 0.1}, {"alpha_theta": 0.01}
    runs = [
        record("sac", a, 0, -1.0), record("sac", a, 1, None),  # best AUC on seed 0 but diverged on seed 1
        record("sac", b, 0, -50.0), record("sac", b, 1, -60.0),
        record("sac", c, 0, -10.0),  # not run on seed 1
        record("sac", b, 5, -40.0), record("sac", a, 5, -1.0),
    ]  # fmt: skip
    assert best_config(runs, ENV, "sac", [0, 1]) == b
    rows = summary_rows(runs, [ENV], ["sac", "copdac_q"], [0, 1], [5])
    assert len(rows) == 1 and rows[0]["config"] == b and [r["seed"] for r in rows[0]["runs"]] == [5]


def test_both_phases_write_records_and_a_rerun_runs_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    grid = {"copdac_q": [{"alpha_theta": 1e-3, "alpha_w": 1e-2, "alpha_v": 1e-2, "sigma_beta": 0.5}],
            "sac": [{"alpha_theta": 1e-3, "alpha_v": 0.1}, {"alpha_theta": 1e-2, "alpha_v": 0.1}]}  # fmt: skip
    argv = [
        "--envs", ENV, "--methods", "copdac_q", "sac", "--steps", "400", "--eval-every", "200", "--eval-episodes", "1",
        "--max-episode-steps", "200", "--select-seeds", "100", "--report-seeds", "0", "1", "--grid", json.dumps(grid),
        "--out-dir", str(tmp_path),
    ]  # fmt: skip
    tasks.main(argv)
    records = load_records(tmp_path / "dpg_paper_tasks.jsonl")
    assert len(records) == 3 + 2 * 2  # 3 selection runs, then 2 report seeds per method
    assert {r["seed"] for r in records} == {100, 0, 1}
    assert all(len(r["curve"]) == 3 for r in records)  # tests at 0, 200, 400
    table = (tmp_path / "dpg_paper_tasks.md").read_text(encoding="utf-8")
    assert "| sb3_pfpn/PuddleWorld-v0 | copdac_q |" in table and "reported on seeds [0, 1]" in table
    assert table.startswith("# DPG's linear learners on the 5.2 machinery with 200-step episodes (not the paper's protocol")
    assert (tmp_path / "dpg_paper_tasks_sb3_pfpn_PuddleWorld-v0.png").stat().st_size > 0
    capsys.readouterr()
    tasks.main(argv)
    assert len(load_records(tmp_path / "dpg_paper_tasks.jsonl")) == 7
    assert "seed" not in capsys.readouterr().out.split("# DPG")[0]  # nothing ran


def test_trace_follows_the_same_training_as_run_job_and_reports_where_the_agent_sits() -> None:
    from sb3_pfpn.experiments.dpg_paper.standard_tasks import run_job, trace_run

    config = {"alpha_theta": 0.01, "alpha_w": 1.0, "alpha_v": 1.0, "sigma_beta": 0.5}
    # seed 6 reaches the goal early; 3000 steps hold no 5000-step cut, so every training episode ends at the goal
    job = run_job("copdac_q_bounded", ENV, config, 6, 3000, 3000, 1)
    trace = trace_run("copdac_q_bounded", ENV, config, 6, 3000, window=500)
    assert trace["terminals"] == job["episodes"] > 0  # the same behaviour draws and updates
    assert 0 < trace["first_terminal"] < 3000
    assert len(trace["obs_mean"]) == len(trace["obs_std"]) == 2
    assert len(trace["mu_mean"]) == len(trace["mu_at_bound"]) == 2
    assert all(-0.05 <= mu <= 0.05 for mu in trace["mu_mean"])  # the bounded actor stays in the Box
    assert all(0.0 <= f <= 1.0 for f in trace["mu_at_bound"])
    # seed 0 never reaches the goal at this config in 3000 steps
    stuck = trace_run("copdac_q_bounded", ENV, config, 0, 3000, window=500)
    assert stuck["first_terminal"] is None and stuck["terminals"] == 0
