"""Learning tests (slow; ``make test-slow``): PFPN must actually learn.

Thresholds come from the benchmark runs in ``benchmarks/results/pendulum/`` (same settings): PPO + PFPN
on Pendulum-v1 reached -147 to -214 after 100k steps over 5 seeds, SB3's Gaussian policy
-188 to -640 (median -537).
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

import sb3_pfpn  # noqa: F401

pytestmark = pytest.mark.slow


def test_ppo_pfpn_learns_pendulum() -> None:
    env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=4, seed=0), gamma=0.9)
    model = PPO(
        "PFPNMlpPolicy",
        env,
        n_steps=1024,
        batch_size=64,
        n_epochs=10,
        learning_rate=1e-3,
        gamma=0.9,
        gae_lambda=0.95,
        seed=0,
        policy_kwargs=dict(n_particles=10),
    )
    model.learn(100_000)
    eval_env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=1, seed=123), training=False, norm_reward=False)
    eval_env.obs_rms = env.obs_rms
    mean_return, _ = evaluate_policy(model, eval_env, n_eval_episodes=10, deterministic=True)
    assert mean_return > -400.0, mean_return


def test_sac_pfpn_learns_pendulum() -> None:
    model = SAC("PFPNMlpPolicy", "Pendulum-v1", learning_rate=1e-3, seed=0, policy_kwargs=dict(n_particles=10))
    model.learn(15_000)
    mean_return, _ = evaluate_policy(model, model.env, n_eval_episodes=10, deterministic=True)
    assert np.isfinite(mean_return) and mean_return > -400.0, mean_return
