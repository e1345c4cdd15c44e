"""The benchmark runner on a tiny real grid, and its pieces."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sb3_pfpn.benchmark import Job, aggregate, expand_grid, load_records
from sb3_pfpn.benchmark.run import auc

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sb3_pfpn.benchmark", *args], capture_output=True, text=True, cwd=cwd, check=False
    )


@pytest.mark.parametrize("name", ["tiny.jsonl", "tiny.jsonl.gz"])
def test_tiny_grid_runs_skips_and_draws(tmp_path: Path, name: str) -> None:
    results = tmp_path / name
    grid = ["--policies", "gaussian", "pfpn", "--envs", "Pendulum-v1", "--seeds", "0", "--timesteps", "2048"]
    grid += ["--eval-freq", "1024", "--eval-episodes", "1", "--results", str(results)]
    first = _cli("run", *grid, "--workers", "2", cwd=tmp_path)
    assert first.returncode == 0, first.stdout + first.stderr
    records = load_records(results)
    assert sorted(r["label"] for r in records) == ["gaussian", "pfpn10"]
    for r in records:
        assert [p["timesteps"] for p in r["curve"]] == [0, 1024, 2048]  # one 2048-step PPO rollout
        assert r["settings"]["hyperparams"]["n_steps"] * r["settings"]["n_envs"] == 2048  # the grid's PPO rollout
        assert r["final_return"] == r["curve"][-1]["mean_return"] < 0  # Pendulum returns are negative
    png = tmp_path / "tiny_ppo.png"  # one figure per algorithm
    assert png.read_bytes()[:8] == PNG_MAGIC
    table = (tmp_path / "tiny.md").read_text(encoding="utf-8")
    assert "| ppo | Pendulum-v1 | gaussian | 1 |" in table and "| ppo | Pendulum-v1 | pfpn10 | 1 |" in table
    # rerun: both jobs are skipped, nothing is appended; --no-report leaves the table and PNG alone
    png.unlink()
    (tmp_path / "tiny.md").write_text("written by another report\n", encoding="utf-8")
    again = _cli("run", *grid, "--workers", "2", "--no-report", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "0 jobs to run, 2 already in" in again.stdout
    assert len(load_records(results)) == 2
    assert not png.exists() and (tmp_path / "tiny.md").read_text(encoding="utf-8") == "written by another report\n"
    # the jobs listing of a larger grid (seeds 0 and 1) prints only the missing jobs, as command lines
    listing = _cli("jobs", *grid[:6], "0", "1", *grid[7:], cwd=tmp_path)
    lines = listing.stdout.strip().splitlines()
    assert len(lines) == 2 and all("--seed 1" in line and " job " in line for line in lines)


def test_grid_expansion_and_keys() -> None:
    jobs = expand_grid(["ppo", "sac"], ["gaussian", "discrete", "pfpn"], ["Pendulum-v1"], [0, 1], 1000)
    # DISCRETE has no SAC policy: left out of SAC's jobs
    assert len(jobs) == 2 * (3 + 2)
    assert not any(j.algo == "sac" and j.family == "discrete" for j in jobs)
    assert [j.seed for j in jobs[:5]] == [0] * 5  # seeds outermost
    assert len({j.key for j in jobs}) == len(jobs)
    base = Job("ppo", "pfpn", "Pendulum-v1", 0, 1000)
    assert base.key == Job("ppo", "pfpn", "Pendulum-v1", 0, 1000).key
    assert base.key != Job("ppo", "pfpn", "Pendulum-v1", 0, 1000, n_particles=5).key
    assert base.key != Job("ppo", "pfpn", "Pendulum-v1", 0, 1000, eval_episodes=3).key
    # n_bins does not touch a PFPN job's settings
    assert base.key == Job("ppo", "pfpn", "Pendulum-v1", 0, 1000, n_bins=3).key
    assert base.settings()["policy_kwargs"]["n_particles"] == 10
    assert Job("ppo", "discrete", "Pendulum-v1", 0, 1000).label == "discrete11"


def test_bad_jobs_are_refused() -> None:
    with pytest.raises(ValueError, match="does not run with 'sac'"):
        Job("sac", "discrete", "Pendulum-v1", 0, 1000)
    with pytest.raises(ValueError, match="unknown policy family 'beta'"):
        expand_grid(["ppo"], ["beta"], ["Pendulum-v1"], [0], 1000)
    with pytest.raises(ValueError, match="timesteps must be a positive integer"):
        Job("ppo", "pfpn", "Pendulum-v1", 0, 0)
    with pytest.raises(ValueError, match="not registered"):
        from sb3_pfpn.benchmark.run import build_model

        build_model(Job("ppo", "pfpn", "NoSuchEnv-v0", 0, 10))


def test_unregistered_env_fails_before_any_job(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    out = _cli("run", "--envs", "Pendulum-v1", "NoSuchEnv-v0", "--results", str(results), cwd=tmp_path)
    assert out.returncode != 0
    assert "'NoSuchEnv-v0' is not registered" in out.stderr and "Traceback" not in out.stderr
    assert not results.exists() and not (tmp_path / "logs").exists()


def test_corrupt_results_file_is_reported_and_kept(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    content = json.dumps({"key": "a"}) + "\n{not json\n"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(ValueError, match=r"r.jsonl:2 is not valid JSON"):
        load_records(path)
    assert path.read_text(encoding="utf-8") == content


def _record(label: str, seed: int, final: float, env: str = "HalfCheetahBulletEnv-v0") -> dict:
    return {
        "key": f"ppo/{label}/{env}/seed{seed}/x",
        "label": label,
        "job": {"algo": "ppo", "env_id": env, "seed": seed, "timesteps": 1000},
        "curve": [{"timesteps": 0, "mean_return": 0.0}, {"timesteps": 1000, "mean_return": final}],
        "final_return": final,
        "auc": final / 2,
        "steps_per_s": 100.0,
    }


def test_aggregate_iqm_and_anchor_normalisation() -> None:
    finals = [1.0, 2.0, 3.0, 100.0]  # IQM: the middle two -> 2.5 (the outlier does not count)
    records = [_record("pfpn10", s, f) for s, f in enumerate(finals)]
    records += [_record("pfpn10", s, 2 * 17.1, env="ReacherBulletEnv-v0") for s in range(4)]
    stats = aggregate(records)
    cheetah = next(c for c in stats["cells"] if c["env"] == "HalfCheetahBulletEnv-v0")
    assert cheetah["final_iqm"][0] == pytest.approx(2.5)
    assert cheetah["final_iqm"][1] <= 2.5 <= cheetah["final_iqm"][2]
    assert cheetah["auc_iqm"][0] == pytest.approx(1.25)
    assert cheetah["final_median"] == 2.5 and cheetah["final_max"] == 100.0
    # normalised by the zoo anchors (2925 and 17.1): Reacher runs score 2.0 each
    (norm,) = stats["normalized"]
    scores = sorted([f / 2925.0 for f in finals] + [2.0] * 4)
    assert norm["iqm"][0] == pytest.approx(np.mean(scores[2:6]))


def test_auc_is_the_time_average() -> None:
    points = [(0, 0.0), (10, 10.0), (20, 10.0)]
    curve = [{"timesteps": t, "mean_return": y} for t, y in points]
    assert auc(curve) == pytest.approx((50 + 100) / 20)


REPO = Path(__file__).resolve().parents[1]


def test_published_grid_files() -> None:
    from sb3_pfpn.benchmark.gridfile import load_grid

    quick = load_grid(REPO / "benchmarks" / "grids" / "quick.yml")
    # the grid file is the quick tier as published: the same 30 jobs as its results file; its
    # PFPN jobs have new keys since the on-policy logits-gain default changed (0.2), and the
    # published PFPN records show as the old default's
    from sb3_pfpn.benchmark.report import display_label

    published = load_records(REPO / quick.results)
    jobs = quick.jobs()
    assert len(jobs) == len(published) == 30
    assert {j.key for j in jobs if j.family != "pfpn"} == {r["key"] for r in published if r["job"]["family"] != "pfpn"}
    assert {j.key for j in jobs if j.family == "pfpn"}.isdisjoint(r["key"] for r in published)
    assert {display_label(r) for r in published if r["job"]["family"] == "pfpn"} == {"pfpn10[logits_gain=0.01]"}
    assert {j.settings()["policy_kwargs"]["logits_gain"] for j in jobs if j.family == "pfpn"} == {1.0}
    full = load_grid(REPO / "benchmarks" / "grids" / "full.yml")
    jobs = full.jobs()
    assert len(jobs) == 5 * 5 * (3 + 2)  # 5 tasks x 5 seeds x (PPO: 3 families, SAC: no DISCRETE)
    budgets = {(j.algo, j.env_id): j.timesteps for j in jobs}
    assert budgets[("ppo", "HalfCheetahBulletEnv-v0")] == 2_000_000 and budgets[("ppo", "HumanoidBulletEnv-v0")] == 3_000_000
    assert budgets[("sac", "ReacherBulletEnv-v0")] == 300_000 and budgets[("sac", "AntBulletEnv-v0")] == 1_000_000


def test_grid_file_options_override_it(tmp_path: Path) -> None:
    grid = str(REPO / "benchmarks" / "grids" / "quick.yml")
    out = _cli(
        "jobs", "--grid", grid, "--seeds", "7", "--policies", "pfpn", "--results", str(tmp_path / "r.jsonl"), cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 2 and all("--seed 7 " in line and "--timesteps 300000 " in line for line in lines)


def test_bad_grid_file_lists_every_problem_before_any_job(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yml"
    bad.write_text(
        "algos: [ppo, dqn]\npolicies: [pfpn, beta]\nenvs: [Pendulum-v1, NoSuchEnv-v0]\nseeds: [0, -1]\n"
        "timesteps: {ppo: 1e6}\neval_episode: 3\n",
        encoding="utf-8",
    )
    results = tmp_path / "r.jsonl"
    out = _cli("run", "--grid", str(bad), "--results", str(results), cwd=tmp_path)
    assert out.returncode != 0 and "Traceback" not in out.stderr
    for problem in (
        "unknown key 'eval_episode'",
        "algos: unknown 'dqn'",
        "policies: unknown 'beta'",
        "'NoSuchEnv-v0' is not registered",
        "seeds: -1 is not a non-negative integer",
        "timesteps.ppo.Pendulum-v1: must be a positive integer (use !!int or 2_000_000), got '1e6'",
    ):
        assert problem in out.stderr, out.stderr
    assert not results.exists() and not (tmp_path / "logs").exists()
    missing = _cli("run", "--grid", str(tmp_path / "nope.yml"), "--results", str(results), cwd=tmp_path)
    assert missing.returncode != 0 and "there is no grid file" in missing.stderr and "nope.yml" in missing.stderr


def test_local_engine_records_a_failed_job_and_retries_it(tmp_path: Path) -> None:
    from sb3_pfpn.benchmark.engines import failures_path, run_grid

    results = tmp_path / "r.jsonl"
    bad = Job("a2c", "gaussian", "NoSuchEnv-v0", 0, 200, eval_freq=100, eval_episodes=1)  # fails in its process
    assert run_grid([bad], results, engine="local", retries=1, progress=False) == [bad.key]
    attempts = [json.loads(line) for line in failures_path(results).read_text(encoding="utf-8").splitlines()]
    assert [a["attempt"] for a in attempts] == [1, 2] and all(a["engine"] == "local" for a in attempts)
    for a in attempts:
        assert a["error"] == "ValueError: env id 'NoSuchEnv-v0' is not registered (is its package installed and imported?)"
        assert a["traceback"].startswith("Traceback (most recent call last):") and "check_env_id" in a["traceback"]
    assert not results.exists()  # a failure is never a result


def test_ray_engine_without_ray_names_the_install_command(tmp_path: Path) -> None:
    code = "import sys; sys.modules['ray'] = None; from sb3_pfpn.benchmark.__main__ import main; main(sys.argv[1:])"
    args = ["run", "--engine", "ray", "--envs", "Pendulum-v1", "--results", str(tmp_path / "r.jsonl")]
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=tmp_path, check=False)
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert "--engine ray needs Ray" in out.stderr and "pip install 'sb3-pfpn[cluster]'" in out.stderr
    assert not (tmp_path / "r.jsonl").exists()


def test_local_engine_retries_a_killed_job_process(tmp_path: Path) -> None:
    import os
    import signal
    import threading
    import time

    from sb3_pfpn.benchmark.engines import failures_path, run_grid

    results = tmp_path / "r.jsonl"
    job = Job("a2c", "gaussian", "Pendulum-v1", 0, 4000, eval_freq=1000, eval_episodes=1)
    failed: list[str] = []
    driver = threading.Thread(target=lambda: failed.extend(run_grid([job], results, retries=1, progress=False)))
    driver.start()
    killed, deadline = None, time.monotonic() + 120
    # kill this test's own job process (a child of this process), no one else's
    while killed is None and driver.is_alive() and time.monotonic() < deadline:
        for entry in Path("/proc").iterdir():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) if entry.name.isdigit() else 0
                if ppid == os.getpid() and b"sb3_pfpn.benchmark\x00job\x00" in (entry / "cmdline").read_bytes():
                    os.kill(int(entry.name), signal.SIGKILL)
                    killed = int(entry.name)
            except OSError:
                continue
        time.sleep(0.2)
    driver.join(timeout=300)
    assert killed is not None and not failed
    (attempt,) = [json.loads(line) for line in failures_path(results).read_text(encoding="utf-8").splitlines()]
    assert attempt["attempt"] == 1 and attempt["error"] == "killed by signal 9"
    assert [r["key"] for r in load_records(results)] == [job.key]  # the second attempt's record, once


@pytest.mark.cluster  # two drivers and two job processes: tens of seconds here (make test-cluster)
def test_local_driver_stopped_by_sigterm_leaves_no_job_behind_and_resumes(tmp_path: Path) -> None:
    import os
    import signal
    import time

    results = tmp_path / "r.jsonl"
    grid = ["--algos", "a2c", "--policies", "gaussian", "--envs", "Pendulum-v1", "--seeds", "0", "--timesteps", "4000"]
    grid += ["--eval-freq", "1000", "--eval-episodes", "1", "--results", str(results), "--no-progress"]
    command = [sys.executable, "-m", "sb3_pfpn.benchmark", "run", *grid]
    driver = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    child, deadline = None, time.monotonic() + 120
    while child is None and driver.poll() is None and time.monotonic() < deadline:
        for entry in Path("/proc").iterdir():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) if entry.name.isdigit() else 0
                if ppid == driver.pid and b"sb3_pfpn.benchmark\x00job\x00" in (entry / "cmdline").read_bytes():
                    child = int(entry.name)
            except OSError:
                continue
        time.sleep(0.2)
    assert child is not None
    driver.send_signal(signal.SIGTERM)  # a scheduler stopping the driver
    driver.communicate(timeout=120)
    assert driver.returncode != 0
    time.sleep(1.0)
    with pytest.raises(ProcessLookupError):  # the job in flight was terminated with the driver
        os.kill(child, 0)
    assert load_records(results) == []
    again = _cli("run", *grid, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "1 jobs to run, 0 already in" in again.stdout and len(load_records(results)) == 1


def test_compare_at_steps_reads_every_budget_off_its_curve() -> None:
    from sb3_pfpn.benchmark.report import compare_at_steps, value_at

    def record(label: str, seed: int, returns: list[float], resampled: int | None = None) -> dict:
        curve = [{"timesteps": 20_000 * i, "mean_return": r} for i, r in enumerate(returns)]
        rec = {"label": label, "job": {"env_id": "E-v0", "seed": seed}, "curve": curve}
        if resampled is not None:
            rec["particles"] = {"resampled_total": resampled}
        return rec

    long_run = record("a", 0, [0.0, 10.0, 20.0, 30.0, 40.0])  # 80k steps
    short_runs = [record("b", s, [0.0, 5.0 * (s + 1), 7.0], resampled=s) for s in range(3)]  # 40k steps
    assert value_at(long_run["curve"], 40_000) == 20.0 and value_at(long_run["curve"], 50_000) == 20.0
    table = compare_at_steps([long_run, *short_runs, record("c", 0, [1.0])], 40_000)
    rows = {line.split(" | ")[1]: line for line in table.splitlines()[2:]}
    assert set(rows) == {"a", "b"}  # "c" stops before 40k: left out
    assert "| 1 | 20.0 (20.0 to 20.0) | s0: 20 |" in rows["a"]
    assert "| 3 | 7.0 (7.0 to 7.0) | s0: 7, s1: 7, s2: 7 |" in rows["b"] and rows["b"].endswith("| 0, 1, 2 |")
    assert rows["a"].endswith("| n/a |")


def test_job_policy_kwargs_must_be_a_dict() -> None:
    import pytest

    from sb3_pfpn.benchmark.grid import Job

    with pytest.raises(ValueError, match="policy_kwargs must be a dict"):
        Job("ppo", "pfpn", "Pendulum-v1", 0, 1000, policy_kwargs=[("logits_gain", 1.0)])  # type: ignore[arg-type]
    job = Job("ppo", "pfpn", "Pendulum-v1", 0, 1000, policy_kwargs={"logits_gain": 1.0})
    assert job.label == "pfpn10[logits_gain=1.0]" and job.settings()["policy_kwargs"]["logits_gain"] == 1.0
    assert job.key != Job("ppo", "pfpn", "Pendulum-v1", 0, 1000).key


def test_job_records_stochastic_evaluation_and_per_update_train_stats(tmp_path: Path) -> None:
    """``eval_stochastic`` adds a stochastic return to every eval point (and keeps old keys valid);
    every PPO update's approx_kl / clip fraction / entropy (and PFPN's weight entropy) is kept."""
    from sb3_pfpn.benchmark.run import run_job

    base = Job("ppo", "pfpn", "Pendulum-v1", 0, 4096, eval_freq=2048, eval_episodes=1)
    job = Job("ppo", "pfpn", "Pendulum-v1", 0, 4096, eval_freq=2048, eval_episodes=1, eval_stochastic=True)
    assert "eval_stochastic" not in base.settings() and job.key != base.key
    assert job.command("r.jsonl")[-1] == "--eval-stochastic"
    record = run_job(job)
    points = record["curve"]
    assert [p["timesteps"] for p in points] == [0, 2048, 4096]
    assert all(p["mean_return_stochastic"] < 0 for p in points)
    assert record["final_return_stochastic"] == points[-1]["mean_return_stochastic"]
    assert record["auc_stochastic"] == auc(points, "mean_return_stochastic")
    stats = record["train_stats"]
    assert [s["timesteps"] for s in stats] == [2048]  # one update between the two rollouts (the last one's is dumped)
    assert stats[0]["approx_kl"] > 0 and 0 <= stats[0]["clip_fraction"] <= 1
    assert 0 < stats[0]["weight_entropy"] <= np.log(10) + 1e-6  # one action dimension, 10 particles
    assert stats[0]["std_median"] > 0
    with pytest.raises(ValueError, match="eval_stochastic"):
        Job("ppo", "pfpn", "Pendulum-v1", 0, 4096, eval_stochastic=1)  # type: ignore[arg-type]


def test_display_label_writes_each_run_against_todays_logits_gain_default(monkeypatch: pytest.MonkeyPatch) -> None:
    """Runs are grouped by the gain they ran with: a record whose settings name no gain ran with
    the 0.1 default (0.01); one that named today's default shows none."""
    import sb3_pfpn.common.options as options
    from sb3_pfpn.benchmark.report import display_label

    def record(algo: str, family: str, policy_kwargs: dict, legacy: bool = False, hyperparams: dict | None = None) -> dict:
        job = Job(algo, family, "Pendulum-v1", 0, 1000, policy_kwargs=policy_kwargs, hyperparams=hyperparams or {})
        settings = job.settings()
        if legacy:
            settings["policy_kwargs"].pop("logits_gain", None)
        return {"job": job.to_dict(), "settings": settings, "label": job.label}

    old_default = record("ppo", "pfpn", {}, legacy=True)
    explicit_one = record("ppo", "pfpn", {"logits_gain": 1.0, "resample": False})
    sac = record("sac", "pfpn", {"logits_gain": 1.0})
    gaussian = record("ppo", "gaussian", {})
    monkeypatch.setattr(options, "ON_POLICY_LOGITS_GAIN", 0.01)
    assert [display_label(r) for r in (old_default, explicit_one, sac, gaussian)] == [
        "pfpn10",
        "pfpn10[logits_gain=1.0,resample=False]",
        "pfpn10[logits_gain=1.0]",
        "gaussian",
    ]
    monkeypatch.setattr(options, "ON_POLICY_LOGITS_GAIN", 1.0)  # after a switch of the default to 1.0
    assert [display_label(r) for r in (old_default, explicit_one, sac, gaussian)] == [
        "pfpn10[logits_gain=0.01]",
        "pfpn10[resample=False]",
        "pfpn10[logits_gain=1.0]",  # off-policy actors keep their own default
        "gaussian",
    ]
    # a grid variant's hyperparameters name its runs, so variants never pool with the default's
    bonus = record("ppo", "pfpn", {"entropy_bonus": "mixture"}, hyperparams={"ent_coef": 0.003})
    weights_bonus = record("ppo", "pfpn", {}, hyperparams={"ent_coef": 0.01})
    assert [display_label(r) for r in (bonus, weights_bonus)] == [
        "pfpn10[ent_coef=0.003,entropy_bonus=mixture]",
        "pfpn10[ent_coef=0.01]",
    ]


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_plot_curves_draws_one_figure_per_algorithm_with_a_panel_per_env(tmp_path: Path) -> None:
    """Two envs of one algorithm share a figure (twice as wide as one env's); another algorithm gets its own."""
    from sb3_pfpn.benchmark.report import format_steps, plot_curves

    def record(algo: str, family: str, env_id: str, seed: int) -> dict:
        job = Job(algo, family, env_id, seed, 2000)
        curve = [{"timesteps": t, "mean_return": float(seed + t / 1000)} for t in (0, 1000, 2000)]
        return {"key": job.key, "job": job.to_dict(), "settings": job.settings(), "label": job.label, "curve": curve}

    records = [
        record(algo, family, env_id, seed)
        for algo, env_ids in (("ppo", ("Pendulum-v1", "MountainCarContinuous-v0")), ("sac", ("Pendulum-v1",)))
        for env_id in env_ids
        for family in ("gaussian", "pfpn")
        for seed in (0, 1)
    ]
    written = plot_curves(records, tmp_path, prefix="grid")
    assert [p.name for p in written] == ["grid_ppo.png", "grid_sac.png"]
    (two_w, _), (one_w, _) = _png_size(written[0]), _png_size(written[1])
    assert two_w == 2 * one_w
    assert [format_steps(x) for x in (0, 50_000, 300_000, 1_500_000, 3e6)] == ["0", "50k", "300k", "1.5M", "3M"]
