"""The multi-goal toys (dynamics, reward, termination against hand numbers) and the experiment pipeline."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO

import sb3_pfpn  # noqa: F401  (registers the envs and the policy aliases)
from sb3_pfpn.envs.multigoal import MultiGoalEnv
from sb3_pfpn.experiments.pfpn_claims.multigoal import (
    NET_KWARGS,
    POLICIES,
    PPO_KWARGS,
    RESAMPLE_INTERVAL,
    goal_rollouts,
    run_experiment,
    start_marginals,
)
from sb3_pfpn.experiments.pfpn_claims.multigoal_report import start_modes, write_report

ENV_2D, ENV_1D = "sb3_pfpn/MultiGoal-v0", "sb3_pfpn/MultiGoal1D-v0"


@pytest.mark.parametrize(("env_id", "dim"), [(ENV_2D, 2), (ENV_1D, 1)])
def test_registered_with_reference_limits(env_id: str, dim: int) -> None:
    env = gym.make(env_id)
    assert env.spec is not None and env.spec.max_episode_steps == 10
    assert env.observation_space.shape == env.action_space.shape == (dim,)
    assert isinstance(env.action_space, gym.spaces.Box)
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    check_env(env.unwrapped)


def test_2d_dynamics_reward_termination() -> None:
    env = gym.make(ENV_2D)
    obs, _ = env.reset(seed=3)
    assert np.array_equal(obs, [0.0, 0.0])
    # the action is clipped to [-1, 1]^2: (3, -3) moves to (1, -1), 0.5 * sqrt(2) from (0.5, -0.5)
    obs, reward, terminated, truncated, info = env.step(np.array([3.0, -3.0]))
    assert np.allclose(obs, [1.0, -1.0]) and reward == pytest.approx(-math.sqrt(0.5))
    assert not terminated and not truncated and info["goal"] == 2
    # the position is clipped too
    obs, *_ = env.step(np.array([1.0, -1.0]))
    assert np.allclose(obs, [1.0, -1.0])
    # (0.4, -0.4): sqrt(0.02) = 0.141 from the goal, not within 0.1
    obs, reward, terminated, *_ = env.step(np.array([-0.6, 0.6]))
    assert np.allclose(obs, [0.4, -0.4]) and reward == pytest.approx(-math.sqrt(0.02)) and not terminated
    # (0.45, -0.45): sqrt(0.005) = 0.0707 < 0.1, the episode ends
    obs, reward, terminated, _, info = env.step(np.array([0.05, -0.05]))
    assert reward == pytest.approx(-math.sqrt(0.005)) and terminated and info["is_success"]


def test_2d_time_limit_and_first_step_goal() -> None:
    env = gym.make(ENV_2D)
    env.reset(seed=0)
    for step in range(1, 11):
        _, reward, terminated, truncated, _ = env.step(np.zeros(2))
        assert reward == pytest.approx(-math.sqrt(0.5)) and not terminated
        assert truncated == (step == 10)
    env.reset()
    _, reward, terminated, _, info = env.step(np.array([-0.5, 0.52]))
    assert terminated and info["goal"] == 3 and reward == pytest.approx(-0.02)


def test_1d_squared_cost_and_reference_threshold() -> None:
    env = gym.make(ENV_1D)
    env.reset(seed=0)
    # 0.2: squared distances 0.2025 (to -0.25) and 0.3025 (to 0.75)
    _, reward, terminated, *_ = env.step(np.array([0.2]))
    assert reward == pytest.approx(-0.2025) and not terminated
    # 0.6: (0.15)^2 = 0.0225 < 0.1 from 0.75
    _, reward, terminated, _, info = env.step(np.array([0.4]))
    assert reward == pytest.approx(-0.0225) and terminated and info["goal"] == 1
    env.reset()
    # -0.5: (0.25)^2 = 0.0625 < 0.1, so the reference's threshold is a distance of sqrt(0.1) ~ 0.316
    _, reward, terminated, _, info = env.step(np.array([-0.5]))
    assert reward == pytest.approx(-0.0625) and terminated and info["goal"] == 0


def test_noise_is_seeded_and_arguments_checked() -> None:
    a, b = MultiGoalEnv(noise=0.1), MultiGoalEnv(noise=0.1)
    assert np.array_equal(a.reset(seed=5)[0], b.reset(seed=5)[0])
    assert np.array_equal(a.step(np.zeros(2))[0], b.step(np.zeros(2))[0])
    with pytest.raises(ValueError, match="goals must be"):
        MultiGoalEnv(goals=((2.0, 0.0),))
    with pytest.raises(ValueError, match="threshold must be"):
        MultiGoalEnv(threshold=0.0)


def test_reference_resample_interval_in_acted_states() -> None:
    # 200 optimizer steps at 512 / 64 = 8 per rollout = 25 rollouts of 512 states
    assert RESAMPLE_INTERVAL == 12_800
    assert POLICIES["pfpn"][1]["resample_interval"] == RESAMPLE_INTERVAL


@pytest.mark.parametrize("policy", ["gaussian", "pfpn"])
def test_start_marginals_agree_with_the_policy_density(policy: str) -> None:
    alias, extra = POLICIES[policy]
    model = PPO(alias, ENV_2D, seed=1, device="cpu", policy_kwargs={**NET_KWARGS, **extra}, **PPO_KWARGS)
    marg = start_marginals(model, ENV_2D, n_grid=41, span=1.0)
    x, p = np.asarray(marg["x"]), np.asarray(marg["p"])
    assert marg["kind"] == "density" and p.shape == (2, 41)
    i, j = 7, 30
    obs = th.zeros(1, 2)
    action = th.tensor([[x[i], x[j]]], dtype=th.float32)
    with th.no_grad():
        _, log_prob, _ = model.policy.evaluate_actions(obs, action)
    assert p[0, i] * p[1, j] == pytest.approx(float(log_prob.exp()), rel=1e-4)


def test_discrete_marginals_are_bin_probabilities() -> None:
    alias, extra = POLICIES["discrete"]
    model = PPO(alias, ENV_2D, seed=1, device="cpu", policy_kwargs={**NET_KWARGS, **extra}, **PPO_KWARGS)
    marg = start_marginals(model, ENV_2D)
    assert marg["kind"] == "mass" and len(marg["x"]) == 10
    assert marg["x"][0] == -1.0 and marg["x"][-1] == 1.0
    assert np.allclose(np.sum(marg["p"], axis=1), 1.0, atol=1e-5)


def test_start_modes_of_factorised_densities() -> None:
    one = [0.0, 1.0, 3.0, 1.0, 0.0]
    two = [1.0, 4.0, 1.0, 0.5, 2.0]  # peaks 4 and 2 (the edge counts: its outer neighbour is -inf)
    assert start_modes({"p": [one, one]}) == 1
    assert start_modes({"p": [two, two]}) == 4  # the outer product of two bimodal marginals
    assert start_modes({"p": [two, one]}) == 2
    assert start_modes({"p": [two]}) == 2
    # modes under 10% of the highest (16) do not count: 4 * 0.2 = 0.8 and 0.2 * 0.2 = 0.04 < 1.6
    assert start_modes({"p": [[1.0, 4.0, 1.0, 0.1, 0.2], [1.0, 4.0, 1.0, 0.1, 0.2]]}) == 1


class _Scripted:
    """A scripted agent: episode ``e`` jumps to goal ``e % 5`` in one step, or to the corner (1, 1) when ``e % 5 == 4``."""

    def __init__(self) -> None:
        self.goals, self.episode = MultiGoalEnv().goals, -1

    def predict(self, obs: np.ndarray, deterministic: bool = False) -> tuple[np.ndarray, None]:
        if np.any(obs):  # away from the start: stay
            return np.zeros(2), None
        self.episode += 1
        k = self.episode % 5
        return (self.goals[k] if k < 4 else np.ones(2)), None


def test_goal_rollouts_count_goals() -> None:
    out = goal_rollouts(_Scripted(), ENV_2D, n_episodes=10, deterministic=True)  # type: ignore[arg-type]
    # episodes 0-3 and 5-8 reach goals 0..3; 4 and 9 wait in the corner, sqrt(0.5) from a goal, until the time limit
    assert out["goal_counts"] == [2, 2, 2, 2] and out["unreached"] == 2
    assert out["distinct_goals"] == 4 and out["distinct_goals_5pct"] == 4
    assert [len(p) for p in out["paths"]] == [2, 2, 2, 2, 11] * 2
    assert out["mean_return"] == pytest.approx(-2 * 10 * math.sqrt(0.5) / 10, abs=1e-4)  # rounded to 4 places


def test_experiment_pipeline_smoke(tmp_path) -> None:
    out = tmp_path / "multigoal.jsonl"
    records = run_experiment(out, ENV_2D, seeds=[0], timesteps=512, n_eval_episodes=4)
    assert sorted(r["policy"] for r in records) == ["discrete", "gaussian", "pfpn"]
    for r in records:
        s = r["stochastic"]
        assert sum(s["goal_counts"]) + s["unreached"] == 4 and len(r["curve"]) == 1
        assert r["ppo_kwargs"]["n_steps"] == 512 and r["deterministic"]["episodes"] == 1
    # resumable: nothing is run twice
    assert len(run_experiment(out, ENV_2D, seeds=[0], timesteps=512, n_eval_episodes=4)) == 3
    payload = write_report(out, ENV_2D, 512, tmp_path / "figs")
    assert set(payload["summary"]) == {"gaussian", "pfpn", "discrete"}
    assert json.loads((tmp_path / "multigoal.json").read_text())["timesteps"] == 512
    assert "| PFPN | 1 |" in (tmp_path / "multigoal.md").read_text()
    for name in ("density", "rollouts", "learning"):
        assert (tmp_path / "figs" / f"multigoal_{name}.png").stat().st_size > 10_000
