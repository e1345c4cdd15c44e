"""``sb3_pfpn.throughput`` (``scripts/bench_throughput.py``): settings checks, the summary's ratios on
hand numbers, and tiny real benchmarks (SAC on Pendulum-v1, both protocols) through the script."""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

import pytest
import torch as th

from sb3_pfpn.throughput import BenchSettings, make_configs, markdown, summarize

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(algo="a2c"), "algo must be one of"),
        (dict(repeats=0), "repeats must be >= 1"),
        (dict(warmup=-1), "warmup must be >= 0"),
        (dict(timesteps=100, block_steps=200), "block_steps must be in"),
        (dict(block_steps=0), "block_steps must be in"),
        (dict(particles=(1,)), "particles must list counts >= 2"),
    ],
)
def test_settings_refuse_bad_values(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BenchSettings(**kwargs)


def _run(config: str, rnd: int, sps: float) -> dict:
    return {
        "config": config,
        "round": rnd,
        "steps_per_s": sps,
        "steps_per_cpu_s": sps,
        "predict_det_us": [100.0],
        "predict_stoch_us": [120.0],
    }


def test_summary_ratios_on_hand_numbers() -> None:
    configs = make_configs([10])
    # listed out of round order: the pairing goes by round
    runs = [_run("pfpn10", 1, 45.0), _run("gaussian", 0, 100.0), _run("pfpn10", 0, 90.0), _run("gaussian", 1, 50.0)]
    runs += [_run("gaussian", 2, 80.0), _run("pfpn10", 2, 60.0)]
    gaussian, pfpn = summarize(runs, configs)
    assert gaussian["ratio_of_medians"] == 1.0 and gaussian["paired_ratio_median"] == 1.0
    assert pfpn["median_steps_per_s"] == 60.0
    assert pfpn["ratio_of_medians"] == pytest.approx(60.0 / 80.0)
    assert pfpn["paired_ratio_median"] == pytest.approx(0.9)  # 0.9, 0.9, 0.75
    assert (pfpn["paired_ratio_min"], pfpn["paired_ratio_max"]) == (pytest.approx(0.75), pytest.approx(0.9))


def test_table_gives_the_ratio_unrounded_below_the_two_decimal_columns() -> None:
    """A ratio of 0.9296 prints as 0.93 in the table's columns; the line under it tells it from a 0.93 target."""
    configs = make_configs([10])
    runs = [_run("gaussian", 0, 100.0), _run("pfpn10", 0, 92.96)]
    rows = summarize(runs, configs)
    info = dict.fromkeys(["command", "date", "cpu_model", "cpu_count", "platform", "python", "torch"], "x")
    info.update(dict.fromkeys(["stable_baselines3", "gymnasium", "sb3_pfpn"], "x"))
    table = markdown(BenchSettings(algo="sac", particles=(10,), repeats=1), "Pendulum-v1", info, rows, [0.5])
    assert "| 0.93 |" in table
    assert "ratio of medians to four decimals: pfpn10 0.9296 (paired 0.9296)." in table


@pytest.mark.parametrize("block", [None, 10])
def test_tiny_sac_benchmark_through_the_script(tmp_path: Path, block: int | None, monkeypatch: pytest.MonkeyPatch) -> None:
    argv = ["bench_throughput.py", "--algo", "sac", "--env", "Pendulum-v1", "--particles", "5", "--repeats", "2"]
    argv += ["--timesteps", "25", "--warmup", "205", "--predict-calls", "5", "--out-dir", str(tmp_path)]
    argv += ["--block-steps", str(block), "--flush-denormal"] if block else []
    monkeypatch.setattr(sys, "argv", argv)
    runpy.run_path(str(ROOT / "scripts" / "bench_throughput.py"), run_name="__main__")
    data = json.loads((tmp_path / "throughput_sac_Pendulum-v1.json").read_text())
    assert [(r["config"], r["round"]) for r in data["runs"]] == [("gaussian", 0), ("pfpn5", 0), ("gaussian", 1), ("pfpn5", 1)]
    for run in data["runs"]:
        assert run["steps"] == 25 and run["warmup_steps"] == 205 and run["learn_s"] > 0
        assert len(run["predict_det_us"]) == 5
        assert run.get("blocks") == (3 if block else None)  # 10 + 10 + 5 steps
    assert data["settings"]["block_steps"] == block
    table = (tmp_path / "throughput_sac_Pendulum-v1.md").read_text()
    assert "| pfpn5 | 5 |" in table
    assert ("interleaved in `learn(10)` blocks" in table) == bool(block)
    assert data["settings"]["flush_denormal"] == bool(block)
    assert ("set_flush_denormal(True)" in table) == bool(block)
    # the setting does not outlive the benchmark: 1e-40 is subnormal, kept when not flushed
    assert th.tensor([1e-40]).mul(1.0).item() != 0.0
