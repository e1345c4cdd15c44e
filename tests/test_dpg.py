"""DPG (COPDAC-Q / COPDAC-GQ): compatible-feature identities, hand-computed updates, the bandit, save/load."""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples

import sb3_pfpn  # noqa: F401  (registers the envs)
from sb3_pfpn import DPG, RBFFeatures, TileCoding
from sb3_pfpn.dpg.policies import MlpPolicy
from sb3_pfpn.envs.bandit import ContinuousBanditEnv
from sb3_pfpn.experiments.dpg_paper.bandit import make_copdac_b


class TinyEnv(gym.Env):
    """2-D observations in [-1, 1]^2, 1-D actions in [-2, 2]: a tiny linear problem."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    action_space = spaces.Box(-2.0, 2.0, (1,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        return np.zeros(2, dtype=np.float32), 0.0, False, False, {}


def explicit_jacobian(policy: MlpPolicy, obs: th.Tensor) -> th.Tensor:
    """J(s) built by autograd, ``(n, m)`` for one observation."""
    mu = policy.actor(obs)[0]
    rows = [
        th.cat([g.reshape(-1) for g in th.autograd.grad(mu[j], list(policy.actor.parameters()))]) for j in range(mu.numel())
    ]
    return th.stack(rows, dim=1)


def test_compatible_identities_on_a_small_mlp_actor() -> None:
    th.manual_seed(0)
    env = gym.make("Pendulum-v1")
    model = DPG("MlpPolicy", env, policy_kwargs=dict(net_arch=[5]), seed=0)
    policy = model.policy
    with th.no_grad():
        policy.w.normal_()
        policy.u.normal_()
    obs = th.randn(1, 3)
    jac = explicit_jacobian(policy, obs)  # (n, m)
    a = th.randn(1, 1)
    terms = model.compatible_terms(obs, a)
    # the jvp route: J^T w and J^T u
    th.testing.assert_close(terms["jw"][0], jac.T @ policy.w)
    th.testing.assert_close(terms["ju"] if terms["ju"] is not None else jac.T @ policy.u, jac.T @ policy.u)
    # the vjp route: phi(s, a) = J (a - mu(s))
    th.testing.assert_close(terms["vjp"](terms["diff"]), jac @ terms["diff"][0])
    # grad_a Q^w(s, a) at a = mu(s) is J^T w
    a_var = terms["mu"].detach().clone().requires_grad_(True)
    q = ((a_var - terms["mu"].detach()) * terms["jw"].detach()).sum() + policy.predict_values(obs).sum()
    (grad_a,) = th.autograd.grad(q, a_var)
    th.testing.assert_close(grad_a[0], jac.T @ policy.w)
    # phi(s, mu(s)) = 0
    at_mu = model.compatible_terms(obs, terms["mu"].detach())
    assert at_mu["vjp"](at_mu["diff"]).abs().max() == 0


#: The paper's linear setting (``LinearPolicy``'s defaults are the bounded, bias-free actor on chosen features).
PAPER_LINEAR = dict(features_extractor_class="FlattenExtractor", bounded_actor=False, actor_bias=True)


def tiny_model(**kwargs) -> DPG:
    kwargs.setdefault("normalize_critic_step", False)
    model = DPG("LinearPolicy", TinyEnv(), gamma=0.9, seed=0, policy_kwargs=PAPER_LINEAR, **kwargs)
    policy = model.policy
    with th.no_grad():
        policy.actor.head[0].weight.copy_(th.tensor([[0.5, -1.0]]))  # theta (actor bias: last entry)
        policy.actor.head[0].bias.fill_(0.2)
        policy.value_net.head[0].weight.copy_(th.tensor([[1.0, 2.0]]))
        policy.value_net.head[0].bias.fill_(-0.5)
        policy.w.copy_(th.tensor([0.3, -0.2, 0.1]))
        policy.u.copy_(th.tensor([0.05, 0.1, -0.1]))
    return model


def transition(done: float = 0.0) -> ReplayBufferSamples:
    # scaled action 0.25 -> env action 0.5 on [-2, 2]
    return ReplayBufferSamples(
        observations=th.tensor([[1.0, 0.5]]),
        actions=th.tensor([[0.25]]),
        next_observations=th.tensor([[0.0, -1.0]]),
        dones=th.tensor([[done]]),
        rewards=th.tensor([[1.5]]),
    )


ALPHAS = {"alpha_theta": 0.1, "alpha_w": 0.2, "alpha_v": 0.3, "alpha_u": 0.4}


def hand(done: float = 0.0) -> dict[str, np.ndarray | float]:
    """The paper's equations by hand for the tiny problem (numpy, no autograd)."""
    s, s2, a, r, gamma = np.array([1.0, 0.5]), np.array([0.0, -1.0]), 0.5, 1.5, 0.9
    theta, bias = np.array([0.5, -1.0]), 0.2
    v, vb = np.array([1.0, 2.0]), -0.5
    w, u = np.array([0.3, -0.2, 0.1]), np.array([0.05, 0.1, -0.1])
    mu = theta @ s + bias  # 0.2
    jac = np.array([s[0], s[1], 1.0])  # d mu / d (theta, bias), n = 3, m = 1
    phi = jac * (a - mu)
    V, V2 = v @ s + vb, v @ s2 + vb
    delta = r + gamma * (1 - done) * V2 - (V + phi @ w)  # (16) with phi(s', mu(s')) = 0
    phi_v, phi_v2 = np.append(s, 1.0), np.append(s2, 1.0)
    return {
        "delta": delta,
        "theta_q": np.append(theta, bias) + 0.1 * jac * (jac @ w),  # (20)
        "theta_nat": np.append(theta, bias) + 0.1 * w,
        "w": w + 0.2 * delta * phi,  # (21) / (25)
        "v_q": np.append(v, vb) + 0.3 * delta * phi_v,  # (22)
        "v_gq": np.append(v, vb) + 0.3 * (delta * phi_v - gamma * (1 - done) * phi_v2 * (phi @ u)),  # (26)
        "u": u + 0.4 * (delta - phi @ u) * phi,  # (27)
    }


def state(model: DPG) -> dict[str, np.ndarray]:
    p = model.policy
    theta = np.append(p.actor.head[0].weight.detach().numpy()[0], p.actor.head[0].bias.detach().numpy())
    v = np.append(p.value_net.head[0].weight.detach().numpy()[0], p.value_net.head[0].bias.detach().numpy())
    return {"theta": theta, "v": v, "w": p.w.numpy().copy(), "u": p.u.numpy().copy()}


@pytest.mark.parametrize("done", [0.0, 1.0])
def test_one_copdac_q_update_matches_the_equations(done: float) -> None:
    model = tiny_model()
    model._update(transition(done), ALPHAS)
    got, want = state(model), hand(done)
    np.testing.assert_allclose(got["theta"], want["theta_q"], rtol=1e-5)
    np.testing.assert_allclose(got["w"], want["w"], rtol=1e-5)
    np.testing.assert_allclose(got["v"], want["v_q"], rtol=1e-5)
    np.testing.assert_allclose(got["u"], [0.05, 0.1, -0.1])  # COPDAC-Q leaves u alone


def test_one_copdac_gq_update_matches_the_equations() -> None:
    model = tiny_model(variant="copdac_gq")
    model._update(transition(), ALPHAS)
    got, want = state(model), hand()
    np.testing.assert_allclose(got["theta"], want["theta_q"], rtol=1e-5)
    np.testing.assert_allclose(got["w"], want["w"], rtol=1e-5)
    np.testing.assert_allclose(got["v"], want["v_gq"], rtol=1e-5)
    np.testing.assert_allclose(got["u"], want["u"], rtol=1e-5)


def test_one_natural_update_matches_the_equations() -> None:
    model = tiny_model(natural=True)
    model._update(transition(), ALPHAS)
    np.testing.assert_allclose(state(model)["theta"], hand()["theta_nat"], rtol=1e-6)


def bandit_model(seed: int = 0, m: int = 10) -> tuple[DPG, ContinuousBanditEnv]:
    return make_copdac_b(m, seed, alpha=0.1)


def mean_action_cost(model: DPG, env: ContinuousBanditEnv) -> float:
    return env.cost(model.policy.actor.head[0].weight.detach().numpy()[:, 0])


def test_copdac_b_solves_the_bandit_at_m10() -> None:
    """COPDAC-B reaches 1% of the initial cost within 4000 steps (200 updates) at m = 10."""
    model, env = bandit_model()
    initial = mean_action_cost(model, env)
    model.learn(4000)
    assert mean_action_cost(model, env) < 0.01 * initial


SCRIPT = textwrap.dedent(
    """
    import json, sys
    import gymnasium as gym
    import sb3_pfpn
    from sb3_pfpn import DPG
    env = gym.make("sb3_pfpn/ContinuousBandit-v0", m=3, problem_seed=0)
    model = DPG.load(sys.argv[1], env=env)
    model.set_random_seed(123)
    model.learn(300, reset_num_timesteps=False)
    print(json.dumps({"theta": model.policy.actor.head[0].weight.detach().flatten().tolist(),
                      "w": model.policy.w.tolist(), "steps": model.num_timesteps}))
    """
)


def test_save_load_continues_identically(tmp_path: Path, fresh_python: Callable[..., dict]) -> None:
    env = gym.make("sb3_pfpn/ContinuousBandit-v0", m=3, problem_seed=0)
    model = DPG("LinearPolicy", env, alpha_theta=0.01, alpha_w=0.05, alpha_v=0.05, seed=0)
    model.learn(300)
    model.save(tmp_path / "dpg.zip")
    model.set_random_seed(123)
    model.learn(300, reset_num_timesteps=False)
    loaded = fresh_python(SCRIPT, str(tmp_path / "dpg.zip"))
    assert loaded["steps"] == model.num_timesteps == 600
    np.testing.assert_array_equal(
        np.array(loaded["theta"], dtype=np.float32), model.policy.actor.head[0].weight.detach().flatten()
    )
    np.testing.assert_array_equal(np.array(loaded["w"], dtype=np.float32), model.policy.w.numpy())


def test_seeded_runs_are_identical() -> None:
    def run() -> list[th.Tensor]:
        model = DPG("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8], value_net_arch=[8]), seed=4)
        model.learn(200)
        return [t.clone() for t in model.policy.state_dict().values()]

    for a, b in zip(run(), run(), strict=True):
        assert th.equal(a, b)


def test_minibatch_mode_and_features_run_on_real_tasks() -> None:
    model = DPG(
        "LinearPolicy",
        "MountainCarContinuous-v0",
        incremental=False,
        batch_size=16,
        variant="copdac_gq",
        policy_kwargs=dict(
            features_extractor_class=TileCoding, features_extractor_kwargs=dict(n_tilings=4, n_tiles=4), actor_bias=True
        ),
        seed=0,
    )
    model.learn(100)
    assert model.policy.n_actor_params == 4 * 25 + 1 and float(model.policy.w.norm()) > 0
    model = DPG("LinearPolicy", "sb3_pfpn/PuddleWorld-v0", policy_kwargs=dict(features_extractor_class=RBFFeatures), seed=0)
    model.learn(100)
    assert th.isfinite(model.policy.w).all()


def test_tile_coding_has_one_active_tile_per_tiling() -> None:
    space = spaces.Box(-1.0, 1.0, (2,))
    tc = TileCoding(space, n_tilings=4, n_tiles=5, normalize=False)
    x = th.rand(100, 2) * 2 - 1
    f = tc(x)
    assert f.shape == (100, 4 * 36)
    assert th.all(f.sum(-1) == 4) and th.all((f == 0) | (f == 1))
    # nearby points share most tiles, far points few
    near = (tc(x) * tc(x + 0.01)).sum(-1).mean()
    far = (tc(x) * tc(-x)).sum(-1).mean()
    assert near > 3 and far < near


def test_bad_input_gets_clear_errors() -> None:
    with pytest.raises(TypeError, match=r"continuous 1-D spaces\.Box"):
        DPG("MlpPolicy", "CartPole-v1")
    with pytest.raises(ValueError, match="alpha_w must be a positive step size"):
        DPG("MlpPolicy", "Pendulum-v1", alpha_w=0.0)
    with pytest.raises(ValueError, match="alpha_theta must be a positive"):
        DPG("MlpPolicy", "Pendulum-v1", alpha_theta=lambda _: -1.0)
    with pytest.raises(ValueError, match="batch_size and gradient_steps must be 1"):
        DPG("MlpPolicy", "Pendulum-v1", batch_size=32)
    with pytest.raises(ValueError, match="variant must be one of"):
        DPG("MlpPolicy", "Pendulum-v1", variant="copdac")
    with pytest.raises(ValueError, match="unbounded"):
        TileCoding(spaces.Box(-np.inf, np.inf, (2,)))
    with pytest.raises(ValueError, match="observation size 2"):
        TileCoding(spaces.Box(-1.0, 1.0, (2,)), low=[0.0, 0.0, 0.0], high=1.0)
    with pytest.raises(ValueError, match="linear baseline"):
        DPG("MlpPolicy", "Pendulum-v1", critic="lstsq", incremental=False, batch_size=64)
    with pytest.raises(ValueError, match="LinearPolicy's actor is linear"):
        DPG("LinearPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8]))
    with pytest.raises(ValueError, match="value_net_arch must be 'auto' or a list"):
        DPG("LinearPolicy", "Pendulum-v1", policy_kwargs=dict(value_net_arch="mlp"))


def test_least_squares_critic_is_deterministic() -> None:
    """COPDAC-B's design has collinear constant columns; its solver must still be deterministic."""

    def run() -> np.ndarray:
        model, _ = bandit_model(m=5)
        model.learn(400)
        return model.policy.actor.head[0].weight.detach().numpy().copy()

    np.testing.assert_array_equal(run(), run())


def test_divergence_is_reported_clearly() -> None:
    env = gym.make("sb3_pfpn/ContinuousBandit-v0", m=3, problem_seed=0)
    model = DPG("LinearPolicy", env, alpha_theta=1e6, alpha_w=1e6, alpha_v=1e6, normalize_critic_step=False, seed=0)
    with pytest.raises(RuntimeError, match=r"DPG diverged.*Reduce alpha_theta") as info:
        model.learn(2000)
    assert isinstance(info.value, ValueError)  # rl_zoo3's -optimize prunes ValueErrors


def test_load_without_env_predicts_like_the_saved_model(tmp_path: Path) -> None:
    """``DPG.load(path)`` with no env (the README's example) restores the actor."""
    model = DPG("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8], value_net_arch=[8]), seed=0)
    model.learn(50)
    model.save(tmp_path / "dpg")
    loaded = DPG.load(tmp_path / "dpg")
    obs = np.random.default_rng(0).normal(size=(4, 3)).astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert th.equal(loaded.policy.w, model.policy.w)
