"""``sb3-pfpn-train -optimize`` on an Optuna RDB storage (SQLite) shared by two worker processes; ``--trial-id`` checks."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import optuna
import pytest
from zoo_subprocess import ENV, TINY_SAC_YAML

from sb3_pfpn.zoo.optimize import PFPN_PARAMS, check_study_args, open_storage


def _train(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "sb3_pfpn.zoo.train", *args],
        cwd=cwd,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.cluster  # two zoo processes and two more runs: about a minute here, run by make test-cluster
def test_two_workers_share_a_sqlite_study_and_trial_ids_are_checked(tmp_path: Path) -> None:
    conf = tmp_path / "sac.yml"
    conf.write_text(textwrap.dedent(TINY_SAC_YAML), encoding="utf-8")
    url = f"sqlite:///{tmp_path / 'db' / 'study.db'}"  # the db/ folder does not exist yet
    base = ["--algo", "sac", "--env", "Pendulum-v1", "--conf-file", str(conf), "--storage", url, "--study-name", "pfpn"]
    base += ["--num-threads", "1", "-f", "logs", "--verbose", "0", "--eval-episodes", "1"]
    optimize = [*base, "-optimize", "--n-trials", "1", "--n-evaluations", "1", "--no-optim-plots"]
    # Optuna's recipe for distributed runs: create the study once, then start the workers
    optuna.create_study(storage=open_storage(url), study_name="pfpn", direction="maximize")
    workers = [_train(*optimize, "--seed", str(seed), cwd=tmp_path) for seed in (1, 2)]
    for worker in workers:
        out, err = worker.communicate(timeout=300)
        assert worker.returncode == 0, f"{out[-2000:]}\n{err[-3000:]}"
    study = optuna.load_study(study_name="pfpn", storage=url)
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(trials) == len(study.trials) == 2  # one trial from each worker, in one study
    assert all(set(PFPN_PARAMS) <= set(t.params) for t in trials)
    # a trial id the study does not hold: a clear error before the zoo starts, not an IndexError
    bad = _train(*base, "--trial-id", "7", cwd=tmp_path)
    out, err = bad.communicate(timeout=300)
    assert bad.returncode != 0 and "IndexError" not in err and "Traceback" not in err
    assert "--trial-id 7: study 'pfpn' in sqlite:///" in err and "has 2 trials (ids 0 to 1)" in err
    # trial 1 is loaded into a short training run
    good = _train(*base, "--trial-id", "1", cwd=tmp_path)
    out, err = good.communicate(timeout=300)
    assert good.returncode == 0, f"{out[-2000:]}\n{err[-3000:]}"
    assert "Loading from Optuna study" in out
    assert str(trials[1].params["n_particles"]) in out  # the stored trial's knob reached the hyperparameters


def test_study_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="neither a journal file nor a database URL"):
        check_study_args(["--storage", "study.txt"])
    with pytest.raises(ValueError, match=r"cannot be opened.*psycopg2-binary"):
        check_study_args(["--storage", "postgresql://user:password@127.0.0.1:1/db"])
    with pytest.raises(ValueError, match="needs the --storage and --study-name"):
        check_study_args(["--trial-id", "3"])
    with pytest.raises(ValueError, match="--trial-id 0 would be ignored"):
        check_study_args(["--storage", "sqlite://", "--study-name", "s", "--trial-id", "0"])


def test_unknown_study_name_is_named(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    optuna.create_study(storage=url, study_name="there")
    with pytest.raises(ValueError, match=r"--study-name 'missing' is not in .* \(its studies: \['there'\]\)"):
        check_study_args(["--storage", url, "--study-name", "missing", "--trial-id", "1"])
