"""The cost-scaling experiment (sb3_pfpn.experiments.cost.scaling): its env is a valid gymnasium env and a run reports
what the table needs."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path
from typing import Any

import pytest
import torch as th
from gymnasium.utils.env_checker import check_env

from sb3_pfpn.experiments.cost.scaling import (
    CostConfig,
    SyntheticEnv,
    run_config,
    sac_actor_call_times,
    sac_step_breakdown,
    step_breakdown,
    widen_gaussian_actor,
    width_floor,
)


def load_profile_step() -> Any:
    """The ``profile_step`` study (``python -m sb3_pfpn.experiments.cost profile_step``; ``scripts/profile_step.py``)."""
    from sb3_pfpn.experiments.cost import profile_step

    return profile_step


def test_synthetic_env_is_valid() -> None:
    env = SyntheticEnv(obs_dim=5, action_dim=3)
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    obs, reward, terminated, truncated, _ = env.step(env.action_space.high)
    assert obs.shape == (5,) and reward == -1.0 and not terminated and not truncated


def test_run_config_reports_speed_memory_and_head_size() -> None:
    gauss = run_config(CostConfig(action_dim=4, n_particles=None, timesteps=64, warmup=64, n_steps=64))
    pfpn = run_config(CostConfig(action_dim=4, n_particles=7, timesteps=64, warmup=64, n_steps=64))
    assert gauss["config"] == "gaussian" and pfpn["config"] == "pfpn7"
    for run in (gauss, pfpn):
        assert run["steps_per_s"] > 0 and run["steps_per_cpu_s"] > 0 and run["peak_rss_mib"] > 10
    # the particle head: a Linear(256, m * n) plus means and log-stds (m, n); the Gaussian's Linear(256, m)
    assert pfpn["head_params"] == 256 * 28 + 28 + 2 * 28
    assert gauss["head_params"] == 256 * 4 + 4


def test_bad_configs_are_refused() -> None:
    import pytest

    for kwargs in (
        dict(action_dim=0, n_particles=None),
        dict(action_dim=3, n_particles=1),
        dict(action_dim=3, n_particles=None, timesteps=0),
    ):
        with pytest.raises(ValueError, match="must be"):
            CostConfig(**kwargs)  # type: ignore[arg-type]


def test_sac_actor_call_times_reports_every_call_of_both_policies() -> None:
    best = sac_actor_call_times(batch=8, obs_dim=3, action_dim=2, n_particles=4, rounds=2)
    assert set(best) == {"grad", "nograd", "adam"}
    for row in best.values():
        assert set(row) == {"gaussian", "pfpn4"} and all(0 < v < 1e6 for v in row.values())


def test_sac_step_breakdown_times_every_part_of_real_sac_steps(capsys: pytest.CaptureFixture[str]) -> None:
    """A tiny real run (SAC on Pendulum-v1) through the script: every part timed, the parts add up."""
    parts = sac_step_breakdown("Pendulum-v1", n_particles=4, train_steps=30, blocks=2, block_steps=5)
    assert list(parts) == ["gaussian", "pfpn4"]
    for us in parts.values():
        assert all(us[p] > 0 for p in ("total", "train", "action_log_prob", "actor_optimizer", "env_step"))
        inside = us["action_log_prob"] + us["actor_optimizer"] + us["critic_optimizer"] + us["buffer_sample"]
        assert us["train_rest"] == pytest.approx(us["train"] - inside)
        assert us["train"] + us["env_step"] < us["total"]
    with pytest.raises(ValueError, match="blocks must be >= 1"):
        sac_step_breakdown("Pendulum-v1", blocks=0)
    script = Path(__file__).resolve().parents[1] / "scripts" / "profile_sac_step.py"
    argv = [
        str(script),
        "--env",
        "Pendulum-v1",
        "--particles",
        "3",
        "--train-steps",
        "30",
        "--blocks",
        "2",
        "--block-steps",
        "5",
    ]
    old, sys.argv = sys.argv, argv
    try:
        runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv = old
    table = capsys.readouterr().out
    assert "| action_log_prob |" in table and "pfpn3 µs/step" in table


@pytest.mark.parametrize(
    ("algo", "overrides", "parts"),
    [
        ("td3", None, ("actor_forward", "actor_target_forward", "actor_optimizer", "critic_optimizer", "buffer_sample")),
        ("ppo", {"n_steps": 32, "batch_size": 16, "n_epochs": 2}, ("act_forward", "evaluate_actions", "optimizer")),
    ],
)
def test_step_breakdown_times_td3_and_ppo_steps(algo: str, overrides: dict | None, parts: tuple[str, ...]) -> None:
    """Tiny real runs on Pendulum-v1: every part of the algorithm timed, the derived parts add up."""
    result = step_breakdown(algo, "Pendulum-v1", n_particles=3, train_steps=32, blocks=2, block_steps=32, overrides=overrides)
    assert list(result) == ["gaussian", "pfpn3"]
    for us in result.values():
        assert all(us[p] > 0 for p in ("total", "train", "env_step", *parts))
        assert us["train"] + us["env_step"] < us["total"]
    inside = ("actor_target_forward", "actor_optimizer", "critic_optimizer", "buffer_sample") if algo == "td3" else parts[1:]
    for us in result.values():
        assert us["train_rest"] == pytest.approx(us["train"] - sum(us[p] for p in inside))
    with pytest.raises(ValueError, match="algo must be one of"):
        step_breakdown("a2c", "Pendulum-v1")


def test_profile_step_script_prints_the_td3_table(capsys: pytest.CaptureFixture[str]) -> None:
    module = load_profile_step()
    module.main(["--algo", "td3", "--env", "Pendulum-v1", "--particles", "3", "--train-steps", "30", "--blocks", "2"])
    table = capsys.readouterr().out
    assert "TD3 on Pendulum-v1" in table and "2 x 25 timed steps each, after 30 untimed" in table
    assert "| actor_target_forward |" in table and "pfpn3 µs/step" in table and "PFPN / Gaussian steps/s:" in table


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_width_floor_times_three_real_models(algo: str) -> None:
    """Tiny real runs on Pendulum-v1: the three models timed, the two differences add up to PFPN's extra."""
    us = width_floor(algo, "Pendulum-v1", n_particles=3, train_steps=40, rounds=2, gradient_steps=4)
    assert set(us) == {"gaussian", "widened", "pfpn3", "width", "mixture"}
    assert all(us[k] > 0 for k in ("gaussian", "widened", "pfpn3"))
    assert us["width"] + us["mixture"] == pytest.approx(us["pfpn3"] - us["gaussian"])
    with pytest.raises(ValueError, match="algo must be 'sac' or 'td3'"):
        width_floor("ppo", "Pendulum-v1")
    with pytest.raises(ValueError, match="rounds must be >= 1"):
        width_floor(algo, "Pendulum-v1", rounds=0)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_widened_gaussian_actor_is_as_wide_as_the_logits_layer_and_still_acts(algo: str) -> None:
    from sb3_pfpn.experiments.cost.throughput import build_model, make_configs

    model, _ = build_model(algo, "Pendulum-v1", make_configs([3])[0], seed=0, overrides={"learning_starts": 10})
    widen_gaussian_actor(model, 6)
    wide = [mod for mod in model.actor.modules() if isinstance(mod, th.nn.Linear) and mod.out_features in (3, 6)]
    assert sum(mod.out_features for mod in wide) == 6  # SAC: two layers of 3, TD3: one of 6 (m = 1, n = 6)
    optimized = {id(p) for group in model.actor.optimizer.param_groups for p in group["params"]}
    assert all(id(p) in optimized for p in model.actor.parameters())
    model.learn(30)  # acts and trains with the widened layers
    action, _ = model.predict(model.env.reset(), deterministic=True)
    assert action.shape == (1, 1)
    if algo == "td3":
        for a, b in zip(model.actor.parameters(), model.actor_target.parameters(), strict=True):
            assert a.shape == b.shape
    with pytest.raises(ValueError, match="width must be at least"):
        widen_gaussian_actor(model, 1)
    pfpn, _ = build_model(algo, "Pendulum-v1", make_configs([3])[1], seed=0)
    with pytest.raises(ValueError, match="Gaussian MlpPolicy"):
        widen_gaussian_actor(pfpn, 6)


def test_profile_step_script_prints_the_width_floor_table(capsys: pytest.CaptureFixture[str]) -> None:
    module = load_profile_step()
    module.main(
        [
            "--algo",
            "sac",
            "--env",
            "Pendulum-v1",
            "--particles",
            "3",
            "--train-steps",
            "30",
            "--width-floor",
            "--rounds",
            "2",
            "--gradient-steps",
            "3",
        ]
    )
    table = capsys.readouterr().out
    assert "SAC train() on Pendulum-v1" in table and "as wide as PFPN's logits layer" in table
    assert "| pfpn3 |" in table and "the layer's width" in table
    with pytest.raises(SystemExit):
        module.main(["--algo", "ppo", "--width-floor"])
