"""The DPG paper's continuous-bandit experiment (Silver et al. 2014, section 5.1).

COPDAC-B runs the package's own :class:`~sb3_pfpn.dpg.DPG` (``critic="lstsq"``, natural actor
step, ``mu = theta``, behaviour ``N(theta, sigma_beta^2 I)``, one actor step per batch of 2m
steps). SAC-B, the stochastic actor-critic baseline, adapts the mean and the log-std of
``N(theta, diag(exp(2 y)))`` with a least-squares critic on the compatible features
``psi = grad_{theta, y} log pi(a)`` (plus a bias) refitted on each batch of 2m steps and the
natural step ``(theta, y) += alpha w``. The paper leaves unstated whether the critic's bias
enters the gradient; ``bias_in_gradient=True`` uses ``F^-1 mean(psi (psi^T w + b))`` (the
bias inside), ``False`` uses ``w`` alone.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise

from sb3_pfpn.dpg.dpg import DPG
from sb3_pfpn.envs.bandit import ContinuousBanditEnv

__all__ = ["make_copdac_b", "run_copdac_b", "run_sac_b"]


class _CostCurve(BaseCallback):
    """Cost of the mean action after every update (every ``every`` steps)."""

    def __init__(self, env: ContinuousBanditEnv, every: int) -> None:
        super().__init__()
        self.env, self.every, self.curve = env, every, []

    def record(self) -> None:
        theta = self.model.policy.actor.head[0].weight.detach().numpy()[:, 0]
        self.curve.append((int(self.num_timesteps), self.env.cost(theta)))

    def _on_training_start(self) -> None:
        self.record()

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            self.record()
        return True


def make_copdac_b(m: int, seed: int, alpha: float, sigma: float = 1.0) -> tuple[DPG, ContinuousBanditEnv]:
    """COPDAC-B as a :class:`DPG` model on the m-dimensional bandit (``theta_0 = 0``).

    :param m: action dimension
    :param seed: seed of the problem (``C``) and of the run
    :param alpha: actor step size (natural step ``theta += alpha w``)
    :param sigma: behaviour std ``sigma_beta`` in action units
    :return: the model and the (unwrapped) bandit, whose ``cost`` scores ``theta``
    """
    env = gym.make("sb3_pfpn/ContinuousBandit-v0", m=m, problem_seed=seed)
    bound = float(env.action_space.high[0])
    noise = NormalActionNoise(np.zeros(m), np.full(m, sigma / bound))  # noise lives in the scaled space
    batch = 2 * m
    model = DPG(
        "LinearPolicy",
        env,
        policy_kwargs=dict(actor_bias=False),
        critic="lstsq",
        incremental=False,
        natural=True,
        alpha_theta=alpha,
        batch_size=batch,
        train_freq=batch,
        learning_starts=batch,
        action_noise=noise,
        buffer_size=max(4 * batch, 1000),
        seed=seed,
        device="cpu",
    )
    with th.no_grad():
        model.policy.actor.head[0].weight.zero_()  # theta = 0
    return model, env.unwrapped


def run_copdac_b(m: int, seed: int, alpha: float, steps: int, sigma: float = 1.0) -> list[tuple[int, float]]:
    """COPDAC-B on the m-dimensional bandit with problem seed ``seed``.

    :param m: action dimension
    :param seed: seed of the problem (``C``) and of the run
    :param alpha: actor step size (natural step ``theta += alpha w``)
    :param steps: environment steps
    :param sigma: behaviour std ``sigma_beta`` in action units
    :return: ``(step, cost of theta)`` after every update
    """
    model, env = make_copdac_b(m, seed, alpha, sigma)
    curve = _CostCurve(env, 2 * m)
    model.learn(steps, callback=curve)
    return curve.curve


def run_sac_b(
    m: int, seed: int, alpha: float, steps: int, sigma: float = 1.0, bias_in_gradient: bool = False
) -> list[tuple[int, float]]:
    """SAC-B on the same bandit (numpy; the baseline is not a package algorithm).

    :param m: action dimension
    :param seed: seed of the problem (``C``) and of the run
    :param alpha: step size of the natural step on ``(theta, y)``
    :param steps: environment steps
    :param sigma: initial policy std ``exp(y_0)``
    :param bias_in_gradient: whether the critic's bias enters the gradient estimate
    :return: ``(step, cost of theta)`` after every update
    """
    env = ContinuousBanditEnv(m=m, problem_seed=seed)
    rng = np.random.default_rng(10_000 + seed)
    theta, y = np.zeros(m), np.full(m, np.log(sigma))
    batch = 2 * m
    curve = [(0, env.cost(theta))]
    for t in range(batch, steps + 1, batch):
        if not (np.all(np.isfinite(theta)) and np.all(np.abs(theta) < 1e6)):  # diverged: the rest is inf
            curve.append((t, float("inf")))
            continue
        std = np.exp(y)
        actions = theta + std * rng.normal(size=(batch, m))
        costs = np.array([env.cost(a) for a in actions])
        z = (actions - theta) / std
        psi = np.concatenate([z / std, z**2 - 1.0], axis=1)  # grad log pi w.r.t. (theta, y), (B, 2m)
        design = np.concatenate([psi, np.ones((batch, 1))], axis=1)
        sol = np.linalg.lstsq(design, -costs, rcond=None)[0]  # critic of the reward = -cost
        w, b = sol[:-1], sol[-1]
        if bias_in_gradient:
            fisher = psi.T @ psi / batch
            step = np.linalg.lstsq(fisher, psi.T @ (psi @ w + b) / batch, rcond=None)[0]
        else:
            step = w
        theta = theta + alpha * step[:m]
        y = np.clip(y + alpha * step[m:], -10.0, 5.0)
        curve.append((t, env.cost(theta)))
    return curve
