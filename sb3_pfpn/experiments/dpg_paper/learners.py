"""Incremental linear learners of the DPG paper's section 5.2, on sparse tile-coded features (numpy).

- :class:`COPDACQ` — the numpy twin of ``DPG("LinearPolicy", ..., variant="copdac_q")`` with
  :class:`~sb3_pfpn.common.features.TileCoding` features: the same equations (16), (20)-(22) on
  the same features, computed on the ``n_tilings`` active tiles only (a test checks it equals the
  package's update transition by transition). The sweep uses it because the SB3 loop around
  ``DPG`` costs ~1 ms per step, 20x the update itself.
- :class:`StochasticActorCritic` (the paper's SAC) — the on-policy stochastic actor-critic of Degris, Pilarski & Sutton 2012
  ("Model-free reinforcement learning with continuous action in practice"), lambda = 0: Gaussian
  ``N(theta_mu^T phi(s), sigma(s)^2)`` per action dimension with ``sigma(s) = exp(theta_sigma^T phi(s))``,
  TD(0) critic ``V(s) = v^T phi(s)``; ``delta = r + gamma V(s') - V(s)``, ``v += alpha_v delta phi``,
  ``theta_mu += alpha_theta delta (a - mu) / sigma^2 phi``,
  ``theta_sigma += alpha_sigma delta ((a - mu)^2 / sigma^2 - 1) phi``.
- :class:`OffPAC` — Degris, White & Sutton 2012 ("Off-policy actor-critic") with lambda = 0 and
  alpha_u = 0 (the paper's setting): the same policy and critic learned from the behaviour
  ``beta = N(mu(s), sigma_beta^2)``, importance weight ``rho = pi(a|s) / beta(a|s)``;
  ``v += alpha_v rho delta phi`` (GTD(0) with its auxiliary weights frozen at 0) and
  ``theta += alpha rho delta grad log pi(a|s)``.

Actions outside the legal range are capped by :func:`run_learner` before the env sees them; the
stochastic learners score the uncapped sample (their policy's own draw), COPDAC-Q the capped one
(as the package's replay buffer stores it). A terminal ``s'`` bootstraps with 0, a truncation
bootstraps with ``V(s')``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_pfpn.common.features import TileCoding

__all__ = [
    "COPDACQ",
    "LEARNERS",
    "NOISE_STREAM",
    "BoundedCOPDACQ",
    "LinearLearner",
    "OffPAC",
    "StochasticActorCritic",
    "TileIndices",
    "evaluate_mean_policy",
    "noise_rng",
    "run_learner",
]


class TileIndices:
    """The active tiles of :class:`~sb3_pfpn.common.features.TileCoding` in numpy (the same tiling).

    :param space: the observation Box
    :param n_tilings: number of tilings
    :param n_tiles: tiles per dimension per tiling
    """

    def __init__(self, space: gym.spaces.Box, n_tilings: int = 8, n_tiles: int = 6) -> None:
        tc = TileCoding(space, n_tilings=n_tilings, n_tiles=n_tiles)
        self.n_features, self.n_tilings, self.n_tiles = tc.features_dim, n_tilings, n_tiles
        self.low, self.width = tc.low.numpy(), tc.width.numpy()  # float32, as TileCoding computes
        self.offsets, self.strides, self.base = tc.offsets.numpy(), tc.strides.numpy(), tc.base.numpy()
        self.value = 1.0 / n_tilings  # TileCoding normalises its features to sum to 1

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Indices ``(n_tilings,)`` of the active features of one observation ``(d,)``."""
        scaled = np.clip((np.asarray(obs, dtype=np.float32) - self.low) / self.width, 0.0, np.float32(self.n_tiles - 1e-6))
        tiles = np.minimum(np.floor(scaled[None, :] + self.offsets).astype(np.int64), self.n_tiles)
        return (tiles * self.strides).sum(-1) + self.base


#: Spawn key of the learners' behaviour-noise stream (see :func:`noise_rng`).
NOISE_STREAM = 1


def noise_rng(seed: int) -> np.random.Generator:
    """The behaviour-noise generator of a run seeded ``seed``: a child stream of ``seed``.

    ``np.random.default_rng(seed)`` would be the very stream of an env reset with ``seed=seed``
    (gymnasium seeds ``np_random`` with ``PCG64(SeedSequence(seed))`` too): on the puddle world the
    env's dynamics noise of step ``t`` was then the behaviour noise of step ``t + 1``, a correlation
    that raised COPDAC-Q's goal rate from about 55% to 80% of the seeds at 12k steps (docs/algorithms/dpg.md).

    :param seed: the run seed
    :return: a generator independent of ``default_rng(seed)``
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(NOISE_STREAM,)))


class LinearLearner:
    """Shared parts: features, the linear baseline ``V(s) = v^T phi(s) (+ b)``, the action box.

    :param features: the tile coder
    :param low: action lower bounds ``(m,)``
    :param high: action upper bounds ``(m,)``
    :param gamma: discount
    :param seed: seed of the behaviour noise; the noise is drawn from the child stream
        ``SeedSequence(seed, spawn_key=(NOISE_STREAM,))``, independent of the stream a gymnasium env
        seeded with the same ``seed`` draws its dynamics noise from (``default_rng(seed)``)
    """

    name = "linear"

    def __init__(self, features: TileIndices, low: np.ndarray, high: np.ndarray, gamma: float, seed: int) -> None:
        self.features, self.gamma = features, gamma
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.m, self.d, self.c = self.low.shape[0], features.n_features, features.value
        self.half_range = (self.high - self.low) / 2
        self.rng = noise_rng(seed)
        self.v, self.v_b = np.zeros(self.d), 0.0

    def value(self, idx: np.ndarray) -> float:
        """``V(s)`` from the active indices."""
        return self.c * float(self.v[idx].sum()) + self.v_b

    def mean(self, idx: np.ndarray) -> np.ndarray:
        """The mean action ``(m,)``."""
        raise NotImplementedError

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The (uncapped) mean action ``(m,)`` at ``obs``: the test policy."""
        return self.mean(self.features(obs))

    def behaviour(self, obs: np.ndarray) -> np.ndarray:
        """A behaviour action ``(m,)`` at ``obs`` (uncapped)."""
        raise NotImplementedError

    def update(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray, terminal: bool) -> float:
        """One incremental update on ``(s, a, r, s')``; returns the TD error ``delta``."""
        raise NotImplementedError

    def params(self) -> list[np.ndarray]:
        """Every weight array (for the divergence check)."""
        return [self.v, np.array([self.v_b])]


class COPDACQ(LinearLearner):
    """COPDAC-Q with a linear actor ``mu(s) = theta^T phi(s) + b`` and behaviour ``N(mu(s), sigma_beta^2)``.

    ``bounded=True`` is the twin of ``LinearPolicy`` with ``bounded_actor=True``:
    ``mu(s) = low + (tanh(theta^T phi(s) + b) + 1) (high - low) / 2``, so ``J(s)`` gains the factor
    ``g = d mu / d pre = (1 - tanh^2) (high - low) / 2`` per action dimension (a deviation: the
    paper's linear actors are unbounded).

    :param features: the tile coder
    :param low: action lower bounds ``(m,)``
    :param high: action upper bounds ``(m,)``
    :param gamma: discount
    :param seed: seed of the behaviour noise
    :param alpha_theta: actor step size
    :param alpha_w: step size of the compatible weights
    :param alpha_v: step size of the baseline
    :param sigma_beta: behaviour std as a fraction of the half-range
    :param bounded: squash the actor's output into the action box (see above)
    :param actor_bias: give the actor (and so ``w``) a bias ``b`` (the twin of ``actor_bias`` of
        ``LinearPolicy``); ``False`` keeps ``b`` and ``w_b`` at 0
    """

    name = "copdac_q"

    def __init__(
        self,
        features: TileIndices,
        low: np.ndarray,
        high: np.ndarray,
        gamma: float,
        seed: int,
        alpha_theta: float = 1e-3,
        alpha_w: float = 1e-2,
        alpha_v: float = 1e-2,
        sigma_beta: float = 0.5,
        bounded: bool = False,
        actor_bias: bool = True,
    ) -> None:
        super().__init__(features, low, high, gamma, seed)
        self.alpha_theta, self.alpha_w, self.alpha_v, self.sigma_beta = alpha_theta, alpha_w, alpha_v, sigma_beta
        self.bounded, self.actor_bias = bounded, actor_bias
        self.theta, self.b = np.zeros((self.m, self.d)), np.zeros(self.m)
        self.w_theta, self.w_b = np.zeros((self.m, self.d)), np.zeros(self.m)

    def _mean_and_slope(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``mu(s)`` and ``g = d mu / d pre`` (ones when unbounded), ``(m,)`` each."""
        pre = self.c * self.theta[:, idx].sum(1) + self.b
        if not self.bounded:
            return pre, np.ones(self.m)
        t = np.tanh(pre)
        return self.low + (t + 1.0) * self.half_range, (1.0 - t * t) * self.half_range

    def mean(self, idx: np.ndarray) -> np.ndarray:
        return self._mean_and_slope(idx)[0]

    def behaviour(self, obs: np.ndarray) -> np.ndarray:
        return self.mean_action(obs) + self.sigma_beta * self.half_range * self.rng.normal(size=self.m)

    def update(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray, terminal: bool) -> float:
        idx, idx2 = self.features(obs), self.features(next_obs)
        mu, g = self._mean_and_slope(idx)
        diff = np.clip(action, self.low, self.high) - mu  # the stored (capped) action, as in DPG
        jw = g * (self.c * self.w_theta[:, idx].sum(1) + self.w_b)  # J(s)^T w, (m,)
        v_next = 0.0 if terminal else self.value(idx2)
        delta = reward + self.gamma * v_next - self.value(idx) - float(diff @ jw)  # (16)
        self.theta[:, idx] += self.alpha_theta * self.c * (g * jw)[:, None]  # (20) theta += alpha J J^T w
        self.w_theta[:, idx] += self.alpha_w * delta * self.c * (g * diff)[:, None]  # (21) w += alpha delta phi(s, a)
        if self.actor_bias:
            self.b += self.alpha_theta * g * jw
            self.w_b += self.alpha_w * delta * g * diff
        self.v[idx] += self.alpha_v * delta * self.c  # (22)
        self.v_b += self.alpha_v * delta
        return delta

    def params(self) -> list[np.ndarray]:
        return [*super().params(), self.theta, self.b, self.w_theta, self.w_b]


class _GaussianActorCritic(LinearLearner):
    """Gaussian policy ``N(theta_mu^T phi + b_mu, exp(theta_sigma^T phi + b_sigma)^2)`` per dimension, TD(0) critic.

    ``sigma`` starts at ``sigma_init`` times the half-range (the DPG paper: "variance initialised
    to half the legal range", read as the standard deviation; ``sigma_init = 1``).
    """

    def __init__(
        self,
        features: TileIndices,
        low: np.ndarray,
        high: np.ndarray,
        gamma: float,
        seed: int,
        alpha_theta: float = 1e-3,
        alpha_sigma: float | None = None,
        alpha_v: float = 1e-2,
        sigma_init: float = 1.0,
    ) -> None:
        super().__init__(features, low, high, gamma, seed)
        self.alpha_theta, self.alpha_v = alpha_theta, alpha_v
        self.alpha_sigma = alpha_theta if alpha_sigma is None else alpha_sigma
        self.theta, self.b = np.zeros((self.m, self.d)), np.zeros(self.m)
        self.theta_sigma = np.zeros((self.m, self.d))
        self.b_sigma = np.log(sigma_init * self.half_range)

    def mean(self, idx: np.ndarray) -> np.ndarray:
        return self.c * self.theta[:, idx].sum(1) + self.b

    def std(self, idx: np.ndarray) -> np.ndarray:
        """``sigma(s)`` ``(m,)``."""
        return np.exp(np.clip(self.c * self.theta_sigma[:, idx].sum(1) + self.b_sigma, -20.0, 5.0))

    def behaviour(self, obs: np.ndarray) -> np.ndarray:
        idx = self.features(obs)
        return self.mean(idx) + self.std(idx) * self.rng.normal(size=self.m)

    def _actor_step(self, idx: np.ndarray, action: np.ndarray, scale: float) -> None:
        """``theta += alpha * scale * grad log pi(a|s)`` for the mean and the log-std."""
        mu, sigma = self.mean(idx), self.std(idx)
        z = (action - mu) / sigma
        g_mu, g_sigma = z / sigma, z**2 - 1.0  # d log pi / d mu, d log pi / d log sigma
        self.theta[:, idx] += self.alpha_theta * scale * self.c * g_mu[:, None]
        self.b += self.alpha_theta * scale * g_mu
        self.theta_sigma[:, idx] += self.alpha_sigma * scale * self.c * g_sigma[:, None]
        self.b_sigma = self.b_sigma + self.alpha_sigma * scale * g_sigma

    def params(self) -> list[np.ndarray]:
        return [*super().params(), self.theta, self.b, self.theta_sigma, np.asarray(self.b_sigma)]


class StochasticActorCritic(_GaussianActorCritic):
    """On-policy stochastic actor-critic (Degris et al. 2012a), lambda = 0 (see the module docstring)."""

    name = "sac"

    def update(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray, terminal: bool) -> float:
        idx, idx2 = self.features(obs), self.features(next_obs)
        v_next = 0.0 if terminal else self.value(idx2)
        delta = reward + self.gamma * v_next - self.value(idx)
        self._actor_step(idx, action, delta)  # from the old critic
        self.v[idx] += self.alpha_v * delta * self.c
        self.v_b += self.alpha_v * delta
        return delta


class OffPAC(_GaussianActorCritic):
    """Off-policy actor-critic (Degris et al. 2012b), lambda = 0, alpha_u = 0, behaviour ``N(mu(s), sigma_beta^2)``.

    :param args: as :class:`StochasticActorCritic`
    :param sigma_beta: behaviour std as a fraction of the half-range
    :param kwargs: as :class:`StochasticActorCritic`
    """

    name = "offpac"

    def __init__(self, *args: Any, sigma_beta: float = 0.5, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.sigma_beta = sigma_beta

    def behaviour(self, obs: np.ndarray) -> np.ndarray:
        return self.mean_action(obs) + self.sigma_beta * self.half_range * self.rng.normal(size=self.m)

    def rho(self, idx: np.ndarray, action: np.ndarray) -> float:
        """``pi(a|s) / beta(a|s)`` (both Gaussians around the same mean)."""
        mu, sigma, s_b = self.mean(idx), self.std(idx), self.sigma_beta * self.half_range
        log_pi = -0.5 * (((action - mu) / sigma) ** 2).sum() - np.log(sigma).sum()
        log_beta = -0.5 * (((action - mu) / s_b) ** 2).sum() - np.log(s_b).sum()
        return float(np.exp(np.clip(log_pi - log_beta, -50.0, 50.0)))

    def update(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray, terminal: bool) -> float:
        idx, idx2 = self.features(obs), self.features(next_obs)
        rho = self.rho(idx, action)
        v_next = 0.0 if terminal else self.value(idx2)
        delta = reward + self.gamma * v_next - self.value(idx)
        self._actor_step(idx, action, rho * delta)  # e_u = rho psi (lambda = 0)
        self.v[idx] += self.alpha_v * rho * delta * self.c  # GTD(0), u = 0: e_v = rho phi
        self.v_b += self.alpha_v * rho * delta
        return delta


class BoundedCOPDACQ(COPDACQ):
    """:class:`COPDACQ` with ``bounded=True``: the twin of ``DPG("LinearPolicy", policy_kwargs=dict(bounded_actor=True))``."""

    name = "copdac_q_bounded"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("bounded", True)
        super().__init__(*args, **kwargs)


LEARNERS: dict[str, type[LinearLearner]] = {
    "copdac_q": COPDACQ,
    "copdac_q_bounded": BoundedCOPDACQ,
    "sac": StochasticActorCritic,
    "offpac": OffPAC,
}


def evaluate_mean_policy(
    learner: LinearLearner, env: gym.Env, episodes: int, seed: int, terminated_out: list[bool] | None = None
) -> float:
    """Mean undiscounted return of the capped mean action over ``episodes`` episodes (seeds ``seed + k``).

    :param terminated_out: if given, one flag per episode is appended: it ended by termination
        (the goal), not by the time limit
    """
    total = 0.0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(np.clip(learner.mean_action(obs), learner.low, learner.high))
            total += float(reward)
            done = terminated or truncated
        if terminated_out is not None:
            terminated_out.append(bool(terminated))
    return total / episodes


def run_learner(
    learner: LinearLearner,
    env_id: str,
    steps: int,
    seed: int,
    eval_every: int,
    eval_episodes: int,
    max_episode_steps: int = 5000,
) -> dict[str, Any]:
    """Train ``learner`` incrementally for ``steps`` env steps with periodic tests of the mean policy.

    :param learner: a fresh learner
    :param env_id: gymnasium id
    :param steps: training steps
    :param seed: env seed (tests use ``10_000 + seed + k``)
    :param eval_every: steps between tests (also one at step 0)
    :param eval_episodes: episodes per test
    :param max_episode_steps: episode cut (the paper: 5000), for training and tests
    :return: ``curve`` (``[step, mean test return]``), ``diverged``, ``wall_s``, ``episodes`` (training
        episodes), ``final_terminated`` (fraction of the final test's episodes that reached a terminal state)
    """
    env = gym.make(env_id, max_episode_steps=max_episode_steps)
    test_env = gym.make(env_id, max_episode_steps=max_episode_steps)
    start = time.perf_counter()
    curve = [[0, evaluate_mean_policy(learner, test_env, eval_episodes, 10_000 + seed)]]
    obs, _ = env.reset(seed=seed)
    episodes, diverged = 0, False
    for t in range(1, steps + 1):
        action = learner.behaviour(obs)
        next_obs, reward, terminated, truncated, _ = env.step(np.clip(action, learner.low, learner.high))
        delta = learner.update(obs, action, float(reward), next_obs, terminated)
        if not math.isfinite(delta) or abs(delta) > 1e12:
            diverged = True
            break
        obs = next_obs
        if terminated or truncated:
            episodes += 1
            obs, _ = env.reset()
        if t % eval_every == 0:
            curve.append([t, evaluate_mean_policy(learner, test_env, eval_episodes, 10_000 + seed)])
    goal: list[bool] = []
    if not diverged:  # the final test once more, recording whether its episodes reached a terminal state
        evaluate_mean_policy(learner, test_env, eval_episodes, 10_000 + seed, goal)
    return {
        "curve": curve,
        "diverged": diverged,
        "wall_s": time.perf_counter() - start,
        "episodes": episodes,
        "final_terminated": float(np.mean(goal)) if goal else 0.0,
    }


def __getattr__(name: str) -> Any:
    # ``SAC``, the name this learner had at ``sb3_pfpn.dpg.baselines`` until 0.2 (it shadowed SB3's SAC)
    if name == "SAC":
        import warnings

        warnings.warn(
            "sb3_pfpn.dpg.baselines.SAC is now sb3_pfpn.experiments.dpg_paper.learners.StochasticActorCritic",
            DeprecationWarning,
            stacklevel=2,
        )
        return StochasticActorCritic
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
