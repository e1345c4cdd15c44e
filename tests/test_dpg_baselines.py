"""The section-5.2 learners (COPDAC-Q twin, SAC, OffPAC) and SAC-B's gradient, against hand numbers and the package."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples

import sb3_pfpn  # noqa: F401  (registers the envs)
from sb3_pfpn import DPG, TileCoding
from sb3_pfpn.experiments.dpg_paper.bandit import sac_b_gradient
from sb3_pfpn.experiments.dpg_paper.learners import COPDACQ, OffPAC, TileIndices, noise_rng, run_learner
from sb3_pfpn.experiments.dpg_paper.learners import StochasticActorCritic as SAC
from sb3_pfpn.experiments.dpg_paper.standard_tasks import make_learner

SPACE_1D = spaces.Box(0.0, 1.0, (1,), dtype=np.float32)


def test_tile_indices_match_tile_coding() -> None:
    space = gym.make("Pendulum-v1").observation_space
    tc, ti = TileCoding(space, n_tilings=8, n_tiles=6), TileIndices(space, 8, 6)
    obs = np.random.default_rng(0).uniform(space.low, space.high, size=(200, 3)).astype(np.float32)
    dense = tc(th.as_tensor(obs)).numpy()
    for k in range(200):
        want = np.zeros(ti.n_features, dtype=np.float32)
        want[ti(obs[k])] = ti.value
        np.testing.assert_array_equal(dense[k], want)


@pytest.mark.parametrize(("bounded", "bias"), [(False, True), (True, True), (True, False)])
def test_copdac_q_twin_equals_the_package_update(bounded: bool, bias: bool) -> None:
    """Transition by transition, the numpy COPDAC-Q and ``DPG("LinearPolicy")`` on TileCoding keep equal
    weights, with the paper's unbounded linear actor, with ``bounded_actor=True`` and without the actor's bias."""
    env_id, gamma, alphas = "sb3_pfpn/PuddleWorld-v0", 0.999, dict(alpha_theta=0.1, alpha_w=0.5, alpha_v=0.5)
    env = gym.make(env_id)
    tiles = dict(features_extractor_class=TileCoding, features_extractor_kwargs=dict(n_tilings=8, n_tiles=6))
    kwargs = dict(bounded_actor=bounded, actor_bias=bias, **tiles)
    model = DPG("LinearPolicy", env_id, gamma=gamma, seed=0, **alphas, normalize_critic_step=False, policy_kwargs=kwargs)
    assert model.policy.actor.is_bounded_linear is bounded
    with th.no_grad():
        for p in model.policy.parameters():
            p.zero_()
    low, high = env.action_space.low, env.action_space.high
    twin = COPDACQ(TileIndices(env.observation_space, 8, 6), low, high, gamma, 0, bounded=bounded, actor_bias=bias, **alphas)
    rng = np.random.default_rng(1)
    step = {k: float(fn(1.0)) for k, fn in model._alpha_fns.items()}
    for k in range(30):
        s, s2 = rng.uniform(0, 1, 2).astype(np.float32), rng.uniform(0, 1, 2).astype(np.float32)
        a = rng.uniform(-0.08, 0.08, 2)  # some outside the legal [-0.05, 0.05]: both use the capped action
        r, done = float(rng.normal(-1, 1)), k % 7 == 6
        scaled = np.clip(a, -0.05, 0.05) / 0.05
        data = ReplayBufferSamples(
            th.as_tensor(s[None]), th.as_tensor(scaled[None], dtype=th.float32), th.as_tensor(s2[None]),
            th.tensor([[float(done)]]), th.tensor([[r]], dtype=th.float32),
        )  # fmt: skip
        model._update(data, step)
        twin.update(s, a, r, s2, done)
    actor, value = model.policy.actor.head[0], model.policy.value_net.head[0]
    np.testing.assert_allclose(actor.weight.detach().numpy(), twin.theta, rtol=1e-4, atol=1e-6)
    if bias:
        np.testing.assert_allclose(actor.bias.detach().numpy(), twin.b, rtol=1e-4, atol=1e-6)
    else:
        assert actor.bias is None and model.policy.w.numel() == twin.theta.size and not twin.b.any()
    w = model.policy.w.numpy()
    np.testing.assert_allclose(w[: twin.theta.size].reshape(twin.theta.shape), twin.w_theta, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(value.weight.detach().numpy()[0], twin.v, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(float(value.bias), twin.v_b, rtol=1e-4, atol=1e-5)
    assert np.abs(twin.theta).max() > 0  # the actor did move
    obs = rng.uniform(0, 1, (5, 2)).astype(np.float32)
    mu = model.policy.actor(th.as_tensor(obs)).detach().numpy()
    np.testing.assert_allclose(mu, [twin.mean_action(o) for o in obs], rtol=1e-4, atol=1e-6)
    if bounded:
        assert np.all((mu >= low) & (mu <= high))


def one_tile_learner(cls: type, **kwargs: float) -> SAC:
    """A learner on 1 tiling x 2 tiles of [0, 1] (3 features, one active, value 1); actions in [-2, 2]."""
    learner = cls(TileIndices(SPACE_1D, 1, 2), np.array([-2.0]), np.array([2.0]), 0.9, 0, **kwargs)
    learner.theta[0, :] = [0.5, -0.3, 0.0]
    learner.b[:] = 0.1
    learner.v[:] = [1.0, 2.0, 0.0]
    learner.v_b = -0.5
    return learner


def test_sac_update_matches_hand_numbers() -> None:
    learner = one_tile_learner(SAC, alpha_theta=0.1, alpha_sigma=0.05, alpha_v=0.2)
    s, s2, a, r = np.array([0.2]), np.array([0.7]), np.array([1.0]), 0.5  # tiles 0 and 1
    # by hand: mu = 0.5 + 0.1, sigma = exp(log 2) = 2 (half the range), V(s) = 0.5, V(s') = 1.5
    mu, sigma, gamma = 0.6, 2.0, 0.9
    delta = r + gamma * 1.5 - 0.5
    g_mu, g_sigma = (a[0] - mu) / sigma**2, ((a[0] - mu) / sigma) ** 2 - 1
    assert math.isclose(learner.update(s, a, r, s2, False), delta)
    np.testing.assert_allclose(learner.theta[0], [0.5 + 0.1 * delta * g_mu, -0.3, 0.0])
    np.testing.assert_allclose(learner.b, [0.1 + 0.1 * delta * g_mu])
    np.testing.assert_allclose(learner.theta_sigma[0], [0.05 * delta * g_sigma, 0.0, 0.0])
    np.testing.assert_allclose(learner.b_sigma, [math.log(2.0) + 0.05 * delta * g_sigma])
    np.testing.assert_allclose(learner.v, [1.0 + 0.2 * delta, 2.0, 0.0])
    assert math.isclose(learner.v_b, -0.5 + 0.2 * delta)


def test_offpac_update_matches_hand_numbers() -> None:
    learner = one_tile_learner(OffPAC, alpha_theta=0.1, alpha_v=0.2, sigma_beta=0.25)  # beta std 0.5
    s, s2, a, r = np.array([0.2]), np.array([0.7]), np.array([1.0]), 0.5
    mu, sigma, s_b = 0.6, 2.0, 0.5
    pdf = lambda x, sd: math.exp(-0.5 * ((x - mu) / sd) ** 2) / sd  # noqa: E731
    rho = pdf(1.0, sigma) / pdf(1.0, s_b)
    delta = r + 0.9 * 1.5 - 0.5
    assert math.isclose(learner.rho(learner.features(s), a), rho, rel_tol=1e-9)
    learner.update(s, a, r, s2, False)
    g_mu, g_sigma = (1.0 - mu) / sigma**2, ((1.0 - mu) / sigma) ** 2 - 1
    np.testing.assert_allclose(learner.theta[0], [0.5 + 0.1 * rho * delta * g_mu, -0.3, 0.0])
    np.testing.assert_allclose(learner.b_sigma, [math.log(2.0) + 0.1 * rho * delta * g_sigma])
    np.testing.assert_allclose(learner.v, [1.0 + 0.2 * rho * delta, 2.0, 0.0])
    # a terminal s' bootstraps with 0
    fresh = one_tile_learner(OffPAC, alpha_theta=0.1, alpha_v=0.2, sigma_beta=0.25)
    assert math.isclose(fresh.update(s, a, r, s2, True), r - 0.5)


def test_sac_b_gradient_both_readings_by_hand() -> None:
    """Costs exactly linear in psi: the fit recovers (w, b); g_out = mean(psi psi^T) w, g_in = mean(psi (psi^T w + b))."""
    theta, y = np.array([0.5, -1.0]), math.log(0.25)
    actions = theta + 0.5 * np.array([[1.0, 0.0], [0.0, -1.0], [1.0, 1.0], [-2.0, 0.5], [0.3, -0.7]])
    diff = actions - theta
    psi = np.column_stack([diff / 0.25, -1.0 + 0.5 * (diff**2).sum(1) / 0.25])
    w, b = np.array([0.3, -0.2, 0.7]), 1.5
    costs = psi @ w + b
    g_theta, g_y, sol = sac_b_gradient(actions, costs, theta, y, bias_in_gradient=False)
    np.testing.assert_allclose(sol, [*w, b], atol=1e-9)
    g = psi.T @ psi @ w / 5
    np.testing.assert_allclose([*g_theta, g_y], g, atol=1e-9)
    g_theta, g_y, _ = sac_b_gradient(actions, costs, theta, y, bias_in_gradient=True)
    np.testing.assert_allclose([*g_theta, g_y], psi.T @ (psi @ w + b) / 5, atol=1e-9)


def test_learners_run_on_the_puddle_world() -> None:
    """COPDAC-Q with the selected-style settings reaches the goal of the puddle world within 5000 steps (seed 0)."""
    env = gym.make("sb3_pfpn/PuddleWorld-v0")
    learner = COPDACQ(TileIndices(env.observation_space), env.action_space.low, env.action_space.high, 0.999, 0)
    result = run_learner(learner, "sb3_pfpn/PuddleWorld-v0", 5000, 0, 5000, 1)
    assert not result["diverged"] and result["episodes"] > 10
    assert result["curve"][-1][1] > -1000  # a test episode that reached the goal (5000 steps of -1 otherwise)


@pytest.mark.parametrize("method", ["copdac_q_bounded", "offpac", "sac"])
def test_behaviour_noise_stream_is_not_the_env_stream(method: str) -> None:
    """A learner seeded like its env must not replay the env's random numbers as its exploration.

    With ``default_rng(seed)`` both were PCG64(SeedSequence(seed)): the puddle world's dynamics
    noise of step t was the behaviour noise of step t + 1.
    """
    env = gym.make("sb3_pfpn/PuddleWorld-v0")
    learner = make_learner(method, env, {}, seed=3)
    env.reset(seed=3)
    env_draws = env.unwrapped.np_random.normal(size=200)
    assert not np.isin(learner.rng.normal(size=200), env_draws).any()
    # the stream is still a function of the seed alone
    assert np.array_equal(make_learner(method, env, {}, seed=3).rng.normal(size=5), noise_rng(3).normal(size=5))
