"""``sb3_pfpn.zoo.records``: real rl_zoo3 training runs (Pendulum-v1, a few hundred steps) as runner records."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from zoo_subprocess import ENV

from sb3_pfpn.benchmark.report import aggregate, write_report
from sb3_pfpn.zoo.records import find_runs, main, read_zoo_yaml, zoo_record

YAML = """
Pendulum-v1:
  n_timesteps: 512
  policy: 'PFPNMlpPolicy'
  n_envs: 2
  n_steps: 128
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(n_particles=4, net_arch=[16])"
"""


def train(tmp_path: Path, folder: str, *extra: str) -> Path:
    """Train with the package's zoo entry point, evaluating every 256 steps; return the ``-f`` folder."""
    conf = tmp_path / "tiny.yml"
    conf.write_text(textwrap.dedent(YAML), encoding="utf-8")
    args = ["--algo", "ppo", "--env", "Pendulum-v1", "--conf-file", str(conf), "--eval-freq", "256", "--eval-episodes", "2"]
    args += ["--num-threads", "1", "--verbose", "0", "-f", folder, *extra]
    done = subprocess.run(
        [sys.executable, "-m", "sb3_pfpn.zoo.train", *args], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return tmp_path / folder


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two seeded runs of one entry in one log folder."""
    tmp_path = tmp_path_factory.mktemp("zoo_records")
    for seed in ("5", "6"):
        train(tmp_path, "logs", "--seed", seed)
    return tmp_path


def test_a_zoo_run_becomes_a_record_with_the_zoos_own_evaluations(two_runs: Path) -> None:
    runs = find_runs(two_runs / "logs")
    assert [r.name for r in runs] == ["Pendulum-v1_1", "Pendulum-v1_2"]
    record = zoo_record(runs[0], "pfpn_tiny")
    with np.load(runs[0] / "evaluations.npz") as data:
        expected = data["results"].mean(axis=1)
        assert [p["timesteps"] for p in record["curve"]] == data["timesteps"].tolist() == [256, 512]
    np.testing.assert_allclose([p["mean_return"] for p in record["curve"]], expected)
    assert record["final_return"] == pytest.approx(expected[-1])
    assert record["job"] == {
        "algo": "ppo",
        "family": "zoo",
        "env_id": "Pendulum-v1",
        "seed": 5,
        "timesteps": 512,
        "eval_freq": 256,
        "eval_episodes": 2,
    }
    hyperparams = record["settings"]["hyperparams"]
    assert hyperparams["policy"] == "PFPNMlpPolicy" and hyperparams["n_steps"] == 128  # the run's config.yml
    assert record["wall_s"] > 0 and record["steps_per_s"] > 0
    assert read_zoo_yaml(runs[0] / "Pendulum-v1" / "args.yml")["seed"] == 5


def test_command_line_writes_records_the_report_reads_and_replaces_reruns(
    two_runs: Path, capsys: pytest.CaptureFixture
) -> None:
    results = two_runs / "zoo.jsonl"
    main(["--runs", f"tiny={two_runs / 'logs'}", "--results", str(results)])
    main(["--runs", f"tiny={two_runs / 'logs' / 'ppo'}", "--results", str(results)])  # same runs again: replaced
    records = [json.loads(line) for line in results.read_text().splitlines()]
    assert sorted(r["job"]["seed"] for r in records) == [5, 6]
    assert "2 record(s) written" in capsys.readouterr().out
    cell = aggregate(records)["cells"][0]
    assert (cell["label"], cell["seeds"]) == ("tiny", [5, 6])
    assert cell["finals"] == [r["final_return"] for r in records]
    table = two_runs / "zoo.md"
    write_report(records, table, "zoo runs")
    text = table.read_text()
    assert "| ppo | Pendulum-v1 | tiny | 2 |" in text and "zoo runs: trained by rl_zoo3" in text
    assert "benchmark/grid.py" not in text  # the runner's grid did not make these runs


def test_bad_input_gets_a_clear_error(two_runs: Path, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="train with --eval-freq"):
        find_runs(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"evaluations\.npz does not exist"):
        zoo_record(tmp_path, "x")
    with pytest.raises(SystemExit):
        main(["--runs", str(two_runs / "logs"), "--results", str(tmp_path / "r.jsonl")])  # no LABEL=
    broken = tmp_path / "ppo" / "Pendulum-v1_1"
    broken.mkdir(parents=True)
    (broken / "evaluations.npz").write_bytes(b"not a zip")
    (broken / "Pendulum-v1").mkdir()
    (broken / "Pendulum-v1" / "args.yml").write_text("- [a, b\n", encoding="utf-8")
    with pytest.raises(ValueError, match="not a readable zoo YAML"):
        zoo_record(broken, "x")
    (broken / "Pendulum-v1" / "args.yml").write_text("algo: ppo\nenv: Pendulum-v1\nseed: null\n", encoding="utf-8")
    with pytest.raises(ValueError, match="without --seed"):
        zoo_record(broken, "x")
    (broken / "Pendulum-v1" / "args.yml").write_text("algo: ppo\nenv: Pendulum-v1\nseed: 1\n", encoding="utf-8")
    with pytest.raises(ValueError, match="has not finished"):  # a run still training: no final model yet
        zoo_record(broken, "x")
    (broken / "Pendulum-v1.zip").write_bytes(b"")
    with pytest.raises(ValueError, match="not a readable EvalCallback file"):
        zoo_record(broken, "x")


def test_config_of_a_trial_id_run_reads_safely(tmp_path: Path) -> None:
    """``--trial-id`` runs dump the activation class; it reads as its name, and other python tags are refused."""
    config = tmp_path / "config.yml"
    config.write_text(
        "!!python/object/apply:collections.OrderedDict\n"
        "- - - policy_kwargs\n"
        "    - activation_fn: !!python/name:torch.nn.modules.activation.ReLU ''\n"
        "      n_particles: 10\n",
        encoding="utf-8",
    )
    assert read_zoo_yaml(config) == {"policy_kwargs": {"activation_fn": "torch.nn.modules.activation.ReLU", "n_particles": 10}}
    config.write_text("!!python/object/apply:os.system ['echo hi']\n", encoding="utf-8")
    with pytest.raises(ValueError, match="not a readable zoo YAML"):
        read_zoo_yaml(config)
