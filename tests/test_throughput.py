"""``sb3_pfpn.experiments.cost.throughput`` (``scripts/bench_throughput.py``): settings checks, the summary's ratios on
hand numbers, and tiny real benchmarks (SAC on Pendulum-v1, both protocols) through the script.
The pooling of several runs (``scripts/pool_throughput.py``) is checked on hand-made documents
of the same layout and on a real tiny benchmark's file."""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

import pytest
import torch as th

from sb3_pfpn.experiments.cost.throughput import BenchSettings, make_configs, markdown, pool_runs, pooled_markdown, summarize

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


def _document(pairs: list[tuple[float, float]], date: str = "2026-12-17T00:00:00+00:00", **settings: object) -> dict:
    """A bench_env document whose round ``r`` timed the Gaussian and pfpn10 at ``pairs[r]`` steps/s."""
    configs = make_configs([10])
    runs = [_run(name, r, sps) for r, pair in enumerate(pairs) for name, sps in zip(("gaussian", "pfpn10"), pair, strict=True)]
    base = dict(algo="td3", timesteps=2000, warmup=400, block_steps=100, flush_denormal=False, algo_kwargs={}, net_kwargs={})
    base.update(settings)
    return {
        "env": "HalfCheetahBulletEnv-v0",
        "machine": {"date": date},
        "settings": base,
        "configs": [{"name": c.name} for c in configs],
        "summary": summarize(runs, configs),
        "runs": runs,
    }


def test_pool_gives_the_median_of_every_round_and_a_run_bootstrap_interval() -> None:
    a = _document([(100.0, 95.0), (100.0, 93.0), (100.0, 94.0)])  # paired 0.95, 0.93, 0.94
    b = _document([(50.0, 45.0), (50.0, 46.0)])  # paired 0.90, 0.92
    pooled = pool_runs([("a", a), ("b", b)], target=0.93, n_boot=2000)
    assert pooled["rounds"] == 5
    assert pooled["pooled_median"] == pytest.approx(0.93)  # of 0.95, 0.93, 0.94, 0.90, 0.92
    assert [r["paired_median"] for r in pooled["runs"]] == [pytest.approx(0.94), pytest.approx(0.91)]
    low, high = pooled["ci95"]
    # a resample of runs is (a, a), (a, b) or (b, b): medians 0.94, 0.93 and 0.91
    assert low == pytest.approx(0.91) and high == pytest.approx(0.94)
    assert pooled["verdict"] == "undecided" and pooled["runs_at_target"] == 1  # a's ratio of medians 0.94, b's 0.92
    assert pool_runs([("a", a), ("b", b)], target=0.90, n_boot=2000)["verdict"] == "met"
    assert pool_runs([("a", a), ("b", b)], target=0.95, n_boot=2000)["verdict"] == "not met"
    assert pool_runs([("a", a)], n_boot=10)["verdict"] is None
    table = pooled_markdown(pooled)
    assert "| a | 2026-12-17T00:00:00+00:00 | 3 | 0.9400 | 0.9400 |" in table
    assert "median 0.9300, 95% interval 0.9100-0.9400" in table
    assert "target 0.93: undecided (1 of 2 runs at it by the ratio of medians)" in table


@pytest.mark.parametrize(
    ("second", "match"),
    [
        (_document([(1.0, 1.0)], block_steps=None), "b: setting 'block_steps' is None, but a has 100"),
        (_document([(1.0, 1.0)], algo="sac"), "b: setting 'algo' is 'sac'"),
        ({**_document([(1.0, 1.0)]), "env": "Pendulum-v1"}, "b: env 'Pendulum-v1'"),
        ({**_document([(1.0, 1.0)]), "configs": [{"name": "gaussian"}]}, r"b: no config 'pfpn10' \(it has \['gaussian'\]\)"),
        ({**_document([(1.0, 1.0)]), "runs": [_run("gaussian", 0, 1.0)]}, "b: round 0 lacks a 'gaussian' or 'pfpn10' run"),
        ({"env": "HalfCheetahBulletEnv-v0", "runs": []}, "b: not a bench_throughput JSON document .no machine, settings"),
        ([1, 2], "b: not a bench_throughput JSON document .no env, machine"),
        ({**_document([(1.0, 1.0)]), "summary": []}, "b: its summary has no row for 'pfpn10'"),
    ],
)
def test_pool_refuses_runs_of_another_protocol(second: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        pool_runs([("a", _document([(1.0, 1.0)])), ("b", second)])


def test_pool_refuses_no_documents_and_no_resamples() -> None:
    with pytest.raises(ValueError, match="at least one benchmark document"):
        pool_runs([])
    with pytest.raises(ValueError, match="n_boot must be >= 1"):
        pool_runs([("a", _document([(1.0, 1.0)]))], n_boot=0)


def test_pool_script_on_real_benchmark_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for seed in ("0", "5"):
        argv = ["bench_throughput.py", "--algo", "sac", "--env", "Pendulum-v1", "--particles", "5", "--repeats", "1"]
        argv += ["--timesteps", "20", "--warmup", "205", "--predict-calls", "2", "--block-steps", "10", "--seed", seed]
        argv += ["--out-dir", str(tmp_path / seed)]
        monkeypatch.setattr(sys, "argv", argv)
        runpy.run_path(str(ROOT / "scripts" / "bench_throughput.py"), run_name="__main__")
    files = [str(tmp_path / seed / "throughput_sac_Pendulum-v1.json") for seed in ("0", "5")]
    out = tmp_path / "pooled.md"
    argv = ["pool_throughput.py", *files, "--config", "pfpn5", "--target", "0.5", "--n-boot", "100", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    runpy.run_path(str(ROOT / "scripts" / "pool_throughput.py"), run_name="__main__")
    table = out.read_text()
    ratios = [
        json.loads(Path(f).read_text())["summary"][1]["paired_ratio_median"] for f in files
    ]  # one round each: the pooled median is the mean of the two
    assert f"median {sum(ratios) / 2:.4f}" in table
    assert "Pooled paired ratio over 2 rounds" in table and "target 0.50:" in table
    assert "- command: `python " in table and "pool_throughput.py " in table and "--target 0.5" in table
    (tmp_path / "other.json").write_text('{"env": "Pendulum-v1"}')
    monkeypatch.setattr(sys, "argv", ["pool_throughput.py", files[0], str(tmp_path / "other.json"), "--config", "pfpn5"])
    with pytest.raises(SystemExit, match="other: not a bench_throughput JSON document"):
        runpy.run_path(str(ROOT / "scripts" / "pool_throughput.py"), run_name="__main__")
    (tmp_path / "broken.json").write_text("{not json")
    monkeypatch.setattr(sys, "argv", ["pool_throughput.py", str(tmp_path / "broken.json")])
    with pytest.raises(SystemExit, match=r"broken\.json: not a readable bench_throughput JSON file"):
        runpy.run_path(str(ROOT / "scripts" / "pool_throughput.py"), run_name="__main__")
