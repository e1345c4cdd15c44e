"""The ablation report on real (tiny) runner records: returns table, diagnostics table and plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sb3_pfpn.benchmark import Job
from sb3_pfpn.benchmark.run import run_job
from sb3_pfpn.experiments.pfpn_claims.ablation_report import diagnostics_table, plot_diagnostics, returns_table


@pytest.fixture(scope="module")
def records() -> list[dict]:
    jobs = [
        Job("ppo", f, "Pendulum-v1", 0, 6144, eval_freq=2048, eval_episodes=1, eval_stochastic=True)
        for f in ("gaussian", "pfpn", "discrete")
    ]
    return [run_job(j) for j in jobs]


def test_returns_table(records: list[dict]) -> None:
    table = returns_table(records)
    pfpn = next(line for line in table.splitlines() if "| pfpn10 |" in line)
    final_stochastic = records[1]["final_return_stochastic"]
    # one seed: the IQM and both CI ends are that seed's value; PFPN lists its resamplings (none in 6k steps)
    assert f"{final_stochastic:.1f} [{final_stochastic:.1f}, {final_stochastic:.1f}]" in pfpn and pfpn.endswith("| 0 |")
    assert next(line for line in table.splitlines() if "| gaussian |" in line).endswith("| n/a |")
    no_stochastic = [{**records[0], "final_return_stochastic": None}]
    del no_stochastic[0]["final_return_stochastic"]
    with pytest.raises(ValueError, match="--eval-stochastic"):
        returns_table(no_stochastic)


def test_diagnostics_table_and_plot(records: list[dict], tmp_path: Path) -> None:
    table = diagnostics_table(records, at=(4096,), window=4096)
    rows = {line.split(" | ")[1]: line.split(" | ")[3:] for line in table.splitlines()[2:]}
    gaussian, pfpn = rows["gaussian"], rows["pfpn10"]
    kl = np.mean([s["approx_kl"] for s in records[1]["train_stats"] if s["timesteps"] <= 4096])
    assert pfpn[0] == f"{kl:.3g}"
    assert gaussian[3] != "-" and pfpn[3] == "-"  # the Gaussian logs its std, PFPN its particles'
    assert gaussian[4] == "-" and float(pfpn[4]) > 0  # PFPN's mixture std at the visited states
    assert gaussian[6].strip(" |") == "-" and 0 < float(pfpn[6].strip(" |")) <= np.log(10) + 1e-6
    # DISCRETE's bins' entropy per dimension: SB3's logged -entropy_loss over one action dimension
    discrete = rows["discrete11"]
    entropy = np.mean([-s["entropy_loss"] for s in records[2]["train_stats"] if s["timesteps"] <= 4096])
    assert discrete[6].strip(" |") == f"{entropy:.3g}" and 0 < entropy <= np.log(11) + 1e-6
    (png,) = plot_diagnostics(records, tmp_path)
    assert png.name == "diagnostics_Pendulum-v1.png" and png.read_bytes()[:4] == b"\x89PNG"


def test_the_command_line_reads_a_gzip_results_file_into_a_new_out_dir(
    records: list[dict], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_pfpn.benchmark.records import append_record
    from sb3_pfpn.experiments.pfpn_claims.ablation_report import main

    results = tmp_path / "tiny.jsonl.gz"
    for record in records:
        append_record(results, record)
    out = tmp_path / "report" / "here"  # not there yet
    argv = ["--results", str(results), "--out-dir", str(out), "--at", "4096", "--window", "4096", "--no-curves"]
    main([*argv, "--collapse-at", "4096"])
    table = (out / "tiny.md").read_text(encoding="utf-8")
    assert "| gaussian |" in table and "| pfpn10 |" in table
    # one PFPN run: the collapse section is there, with its run and no correlation
    assert "## Weight collapse against return" in table and "| Pendulum-v1 | 1 |" in table
    assert sorted(p.name for p in out.iterdir()) == ["tiny.md", "tiny_diagnostics_Pendulum-v1.png"]  # no curves PNG
    assert (out / "tiny_diagnostics_Pendulum-v1.png").read_bytes()[:4] == b"\x89PNG"
    # a bad window is refused before anything is rewritten
    before = (out / "tiny.md").read_bytes()
    for flag in ("--collapse-at", "--late", "--window"):
        capsys.readouterr()
        with pytest.raises(SystemExit):
            main([*argv, flag, "0"])
        assert f"{flag} must be > 0 env steps, got 0" in capsys.readouterr().err
    assert (out / "tiny.md").read_bytes() == before


def test_late_table_reads_each_runs_last_evaluations(records: list[dict]) -> None:
    from sb3_pfpn.experiments.pfpn_claims.ablation_report import late_table

    table = late_table(records, last=2048)
    row = next(line for line in table.splitlines() if "| pfpn10 |" in line).split(" | ")
    curve = records[1]["curve"]
    end = curve[-1]["timesteps"]
    y = np.array([p["mean_return"] for p in curve if p["timesteps"] >= end - 2048])
    assert len(y) == 2  # the last two evaluations (every 2048 steps)
    assert row[3:] == [str(len(y)), f"{y.mean():.0f}", f"{y.std():.0f}", f"{y.min():.0f} |"]
    with pytest.raises(ValueError, match="must be > 0"):
        late_table(records, last=0)


def test_collapse_table_ranks_pfpn_runs_by_weight_entropy_against_return(records: list[dict]) -> None:
    """Four copies of the real PFPN record with their weight entropy and returns set in known orders."""
    from sb3_pfpn.experiments.pfpn_claims.ablation_report import collapse_table

    pfpn = records[1]
    runs = []
    for i, (scale, final, auc) in enumerate([(0.2, 40.0, 1.0), (0.4, 30.0, 3.0), (0.6, 20.0, 2.0), (0.8, 10.0, 4.0)]):
        stats = [{**s, "weight_entropy": s["weight_entropy"] * scale} for s in pfpn["train_stats"]]
        runs.append({**pfpn, "key": f"{pfpn['key']}/{i}", "train_stats": stats, "final_return": final, "auc": auc})
    entropy = [np.mean([s["weight_entropy"] for s in r["train_stats"] if 2048 < s["timesteps"] <= 4096]) for r in runs]
    table = collapse_table([records[0], records[2], *runs], at=4096, window=2048)  # Gaussian, DISCRETE left out
    (row,) = table.splitlines()[2:]
    cells = row.split(" | ")
    assert cells[:2] == ["| Pendulum-v1", "4"]
    assert cells[2] == f"{min(entropy):.2f} to {max(entropy):.2f}"  # one action dimension: per-dim = summed
    assert cells[3].startswith("-1.00 [")  # entropy up, final return down: rho = -1
    assert cells[4].startswith("0.80 [")  # AUC ranks 1, 3, 2, 4 against 1, 2, 3, 4
    # too few runs, or a constant column, gives no correlation rather than NaN
    assert collapse_table(runs[:2], at=4096, window=2048).splitlines()[2].endswith("| - | - |")
    same = [{**r, "final_return": 5.0} for r in runs]
    assert collapse_table(same, at=4096, window=2048).splitlines()[2].split(" | ")[3] == "-"
    with pytest.raises(ValueError, match="must be > 0"):
        collapse_table(runs, at=0)
