"""Re-evaluating saved PFPN runs under each deterministic rule (sb3_pfpn.experiments.pfpn_claims.deterministic_rules)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sb3_pfpn.benchmark import Job
from sb3_pfpn.benchmark.run import run_job
from sb3_pfpn.experiments.pfpn_claims.deterministic_rules import evaluate_run, evaluate_saved_runs, rules_table


def test_saved_run_is_evaluated_under_every_rule_and_resumes(tmp_path: Path) -> None:
    job = Job(
        "ppo",
        "pfpn",
        "Pendulum-v1",
        3,
        2048,
        eval_freq=2048,
        eval_episodes=1,
        policy_kwargs={"logits_gain": 1.0, "resample": False},
    )
    run_job(job, save_dir=str(tmp_path / "runs"))
    run_dir = tmp_path / "runs" / job.key.replace("/", "_")
    assert json.loads((run_dir / "job.json").read_text())["settings"]["policy_kwargs"]["logits_gain"] == 1.0
    record = evaluate_run(run_dir, episodes=2)
    # labelled against today's defaults: gain 1.0 is the default, so it is not shown
    assert (record["label"], record["env_id"], record["seed"]) == ("pfpn10[resample=False]", "Pendulum-v1", 3)
    assert sorted(record["returns"]) == ["density", "mean", "stochastic", "top"]
    assert all(len(v) == 2 and max(v) < 0 for v in record["returns"].values())  # Pendulum returns are negative
    # "top" and "mean" are different actions of the same network: with gain-1 weights their returns differ
    assert record["returns"]["top"] != record["returns"]["mean"]
    results = tmp_path / "rules.jsonl"
    first = evaluate_saved_runs(tmp_path / "runs", episodes=2, results=results)
    again = evaluate_saved_runs(tmp_path / "runs", episodes=2, results=results)  # read back, not re-run
    assert first == again and len(results.read_text().splitlines()) == 1
    table = rules_table(first)
    diff = np.mean(first[0]["returns"]["mean"]) - np.mean(first[0]["returns"]["top"])
    assert "| Pendulum-v1 | pfpn10[resample=False] | 1 |" in table and f"{diff:+.1f}, {int(diff > 0)}/1" in table
    older = [{**first[0], "returns": {k: v for k, v in first[0]["returns"].items() if k != "density"}}]
    row = rules_table(older).splitlines()[-1].split(" | ")
    assert row[5] == "-" and row[-2] == "-"  # a rule a record lacks is left out, not guessed


def test_non_runs_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a saved benchmark run"):
        evaluate_run(tmp_path)
    job = Job("ppo", "gaussian", "Pendulum-v1", 0, 2048, eval_freq=2048, eval_episodes=1)
    run_job(job, save_dir=str(tmp_path))
    with pytest.raises(ValueError, match="no particle head"):
        evaluate_run(tmp_path / job.key.replace("/", "_"))
