"""The main job: train PPO with a PFPN policy on a PyBullet task, evaluate, save.

``make train`` (``scripts/train_pfpn.py``) calls :func:`train_and_evaluate`.
Hyperparameters are the PFPN reference's PPO Bullet settings:
2048-step rollouts, minibatch 128, 10 epochs, clip 0.2, GAE 0.95, grad-norm clip
1.0, learning rate 3e-4, separate [256, 256] ReLU actor and critic, 10 particles;
observations and rewards are normalised with ``VecNormalize`` as rl_zoo3 does.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

from sb3_pfpn.common.callbacks import PFPNLoggerCallback
from sb3_pfpn.common.particle_head import ParticleHead

__all__ = ["TrainSummary", "train_and_evaluate"]

PPO_REFERENCE_KWARGS: dict = dict(
    n_steps=2048,
    batch_size=128,
    n_epochs=10,
    gamma=0.99,
    gae_lambda=0.95,
    clip_range=0.2,
    learning_rate=3e-4,
    max_grad_norm=1.0,
    ent_coef=0.0,
)


@dataclass
class TrainSummary:
    """Where everything went and how the trained policy did."""

    env_id: str
    timesteps: int
    seed: int
    n_particles: int
    train_seconds: float
    steps_per_second: float
    eval_episodes: int
    eval_return_mean: float
    eval_return_std: float
    dead_particles: int
    resampled_total: int
    model_path: str
    vecnormalize_path: str
    tensorboard_dir: str
    summary_path: str


def _check_env_id(env_id: str) -> None:
    if env_id not in gym.registry:
        import pybullet_envs_gymnasium  # noqa: F401  (registers the *BulletEnv-v0 ids)
    if env_id not in gym.registry:
        raise ValueError(
            f"Unknown environment id {env_id!r}. PyBullet tasks look like 'HalfCheetahBulletEnv-v0' "
            "(pip install pybullet_envs_gymnasium); gymnasium ones like 'Pendulum-v1'."
        )


def train_and_evaluate(
    env_id: str = "HalfCheetahBulletEnv-v0",
    timesteps: int = 100_000,
    seed: int = 0,
    out: str | Path = "runs",
    n_particles: int = 10,
    eval_episodes: int = 5,
    progress_bar: bool = True,
    verbose: int = 1,
) -> TrainSummary:
    """Train PPO + PFPN, evaluate the deterministic policy, save model and statistics.

    :param env_id: gymnasium id (PyBullet ids are registered on demand)
    :param timesteps: training budget in environment steps
    :param seed: random seed
    :param out: output folder; the run goes to ``out/ppo_pfpn_<env>_<seed>/``
    :param n_particles: particles per action dimension
    :param eval_episodes: deterministic evaluation episodes on a separate env
    :param progress_bar: show SB3's progress bar
    :param verbose: SB3 verbosity
    :return: the summary (also written as ``summary.json``)
    """
    if timesteps < 1:
        raise ValueError(f"timesteps must be a positive integer, got {timesteps}")
    _check_env_id(env_id)
    th.set_num_threads(1)
    run_dir = Path(out) / f"ppo_pfpn_{env_id}_{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    env = VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), gamma=PPO_REFERENCE_KWARGS["gamma"])
    model = PPO(
        "PFPNMlpPolicy",
        env,
        policy_kwargs=dict(n_particles=n_particles, net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=th.nn.ReLU),
        tensorboard_log=str(run_dir / "tb"),
        seed=seed,
        verbose=verbose,
        **PPO_REFERENCE_KWARGS,
    )
    start = time.perf_counter()
    model.learn(timesteps, callback=PFPNLoggerCallback(), progress_bar=progress_bar, tb_log_name="PPO_PFPN")
    train_seconds = time.perf_counter() - start

    model_path = run_dir / "model.zip"
    norm_path = run_dir / "vecnormalize.pkl"
    model.save(model_path)
    env.save(str(norm_path))

    eval_env = VecNormalize.load(str(norm_path), make_vec_env(env_id, n_envs=1, seed=seed + 10_000))
    eval_env.training, eval_env.norm_reward = False, False
    returns, _ = evaluate_policy(
        model, eval_env, n_eval_episodes=eval_episodes, deterministic=True, return_episode_rewards=True
    )
    head = model.policy.action_net
    assert isinstance(head, ParticleHead)
    summary = TrainSummary(
        env_id=env_id,
        timesteps=timesteps,
        seed=seed,
        n_particles=n_particles,
        train_seconds=round(train_seconds, 1),
        steps_per_second=round(timesteps / train_seconds, 1),
        eval_episodes=eval_episodes,
        eval_return_mean=float(np.mean(returns)),
        eval_return_std=float(np.std(returns)),
        dead_particles=int(head.dead_mask().sum()),
        resampled_total=int(head.n_resampled),
        model_path=str(model_path),
        vecnormalize_path=str(norm_path),
        tensorboard_dir=str(run_dir / "tb"),
        summary_path=str(run_dir / "summary.json"),
    )
    Path(summary.summary_path).write_text(json.dumps(asdict(summary), indent=2) + "\n", encoding="utf-8")
    return summary
