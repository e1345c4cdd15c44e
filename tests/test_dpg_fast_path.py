"""DPG's fast paths and its defaults: closed-form linear Jacobian, one-forward Jacobian, mode switches, stability."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.torch_layers import FlattenExtractor

import sb3_pfpn  # noqa: F401  (registers the envs)
from sb3_pfpn import DPG, TileCoding
from sb3_pfpn.dpg import DivergenceError
from sb3_pfpn.dpg.incremental import LinearKernel
from sb3_pfpn.dpg.policies import DPGPolicy


def autograd_jacobian(policy: DPGPolicy, obs: th.Tensor) -> th.Tensor:
    """``J(s)`` ``(n, m)`` of one observation ``(1, d)``, one backward per action dimension."""
    mu = policy.actor(obs)[0]
    params = list(policy.actor.parameters())
    rows = [th.autograd.grad(mu[j], params, retain_graph=True) for j in range(mu.numel())]
    return th.stack([th.cat([g.reshape(-1) for g in row]) for row in rows], 1)


@pytest.mark.parametrize("bounded", [False, True])
def test_closed_form_linear_jacobian_is_phi_kron_identity(bounded: bool) -> None:
    """LinearPolicy on tile coding, m = 2 (puddle world): J(s) = phi(s) (x) I_2 (plus I_2 for the bias);
    with ``bounded_actor=True`` each column scaled by the BoxSquash slope. Both equal autograd's J."""
    model = DPG(
        "LinearPolicy",
        "sb3_pfpn/PuddleWorld-v0",
        policy_kwargs=dict(
            features_extractor_class=TileCoding, features_extractor_kwargs=dict(n_tilings=3, n_tiles=4), bounded_actor=bounded
        ),
        seed=0,
    )
    assert model.policy.actor.is_linear is not bounded and model.policy.actor.is_bounded_linear is bounded
    with th.no_grad():
        for p in model.policy.actor.parameters():
            p.normal_()
    obs = th.rand(3, 2)
    mu, jac = model.actor_jacobian(obs)
    assert jac.shape == (3, model.policy.n_actor_params, 2)
    for b in range(3):
        th.testing.assert_close(jac[b], autograd_jacobian(model.policy, obs[b : b + 1]))
    th.testing.assert_close(mu, model.policy.actor(obs))


@pytest.mark.parametrize("batch", [1, 16])
def test_mlp_terms_match_the_explicit_jacobian(batch: int) -> None:
    """B = 1: one forward + per-output backward; B = 16: the torch.func jvp/vjp route. Both equal J built by hand."""
    model = DPG("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[6]), variant="copdac_gq", seed=0)
    policy = model.policy
    with th.no_grad():
        policy.w.normal_()
        policy.u.normal_()
    obs, actions = th.randn(batch, 3), th.rand(batch, 1) * 4 - 2
    terms = model.compatible_terms(obs, actions)
    for b in range(batch):
        jac = autograd_jacobian(policy, obs[b : b + 1])  # (n, 1)
        th.testing.assert_close(terms["jw"][b], jac.T @ policy.w)
        th.testing.assert_close(terms["ju"][b], jac.T @ policy.u)
        th.testing.assert_close(terms["phi"][b], jac @ terms["diff"][b], rtol=1e-5, atol=1e-6)


def test_mode_switches_are_skipped_for_mode_free_policies(monkeypatch: pytest.MonkeyPatch) -> None:
    """SB3 asks for a train/eval switch twice per step; a policy without dropout or batch norm never walks its modules."""
    model = DPG("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8], value_net_arch=[8]), seed=0)
    calls = []
    original = th.nn.Module.train

    def counting_train(self: th.nn.Module, mode: bool = True) -> th.nn.Module:
        calls.append(type(self).__name__)
        return original(self, mode)

    monkeypatch.setattr(th.nn.Module, "train", counting_train)
    model.learn(50)
    assert calls == []
    assert model._n_updates == 50


def test_default_mlp_policy_is_bounded_and_does_not_diverge_on_pendulum() -> None:
    """The issue's report: the unbounded actor diverged after 268 updates of Pendulum-v1 (seed 0); the default does not.

    (The report's settings were the 0.2 defaults: the paper's critic steps, alpha 1e-3 / 1e-2 / 1e-2, Gaussian noise 0.1.)
    """
    old = dict(alpha_theta=1e-3, alpha_w=1e-2, alpha_v=1e-2, normalize_critic_step=False,
               action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)))  # fmt: skip
    unbounded = DPG("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(bounded_actor=False), seed=0, **old)
    with pytest.raises(DivergenceError):
        unbounded.learn(400)
    model = DPG("MlpPolicy", "Pendulum-v1", seed=0)
    model.learn(1500)
    assert model._n_updates == 1500
    obs = th.as_tensor(np.random.default_rng(0).uniform(-8, 8, size=(256, 3)), dtype=th.float32)
    with th.no_grad():
        mu = model.policy.actor(obs)
    assert mu.abs().max() <= 2.0 and th.isfinite(model.policy.w).all()


def test_normalized_critic_step_matches_hand_numbers() -> None:
    """``normalize_critic_step=True``: (21)/(22) divided by 1 + alpha_w |phi|^2 + alpha_v |grad_v V|^2."""
    from tests.test_dpg import ALPHAS, hand, state, tiny_model, transition

    model = tiny_model(normalize_critic_step=True)
    model._update(transition(), ALPHAS)
    got, plain = state(model), hand()
    s, mu, a = np.array([1.0, 0.5]), 0.2, 0.5
    phi = np.array([s[0], s[1], 1.0]) * (a - mu)
    grad_v = np.append(s, 1.0)
    scale = 1.0 / (1.0 + 0.2 * phi @ phi + 0.3 * grad_v @ grad_v)
    w0, v0 = np.array([0.3, -0.2, 0.1]), np.array([1.0, 2.0, -0.5])
    np.testing.assert_allclose(got["w"], w0 + scale * (plain["w"] - w0), rtol=1e-5)
    np.testing.assert_allclose(got["v"], v0 + scale * (plain["v_q"] - v0), rtol=1e-5)
    np.testing.assert_allclose(got["theta"], plain["theta_q"], rtol=1e-5)  # the actor step is the paper's


def test_defaults_check_records_the_issue_case() -> None:
    """The defaults check's run (``python -m sb3_pfpn.experiments.dpg_paper.defaults_check``): the issue's 300-step
    Pendulum case no longer diverges."""
    from sb3_pfpn.experiments.dpg_paper.defaults_check import run_default, summarize

    record = run_default("Pendulum-v1", 0, 300, eval_episodes=1)
    assert not record["diverged"] and record["n_updates"] == 300 and record["final_return"] < 0
    table = summarize([record])
    assert table[-1].startswith("| dpg | MlpPolicy, defaults (alpha 0.01/1.0/1.0, OU 0.3 dt 0.2, FlattenExtractor,")
    assert "| Pendulum-v1 | 300 | [0] | 0 |" in table[-1]
    assert record["resolved"]["normalize_critic_step"] == "True" and record["resolved"]["features"] == "FlattenExtractor"
    old = {k: v for k, v in record.items() if k != "resolved"}  # a record of the 0.2 defaults, before "resolved"
    assert summarize([old])[-1].startswith("| dpg | MlpPolicy, defaults of 0.2 | Pendulum-v1 |")


def test_defaults_check_runs_documented_settings_and_counts_goals() -> None:
    """The check also runs a documented setting (LinearPolicy, noise_std) and records goal-reaching episodes."""
    from sb3_pfpn.experiments.dpg_paper.defaults_check import run_default, summarize

    kwargs = dict(gamma=0.999, noise_std=0.5, policy_kwargs=dict(bounded_actor=True, features_extractor_class="TileCoding"))
    record = run_default("sb3_pfpn/PuddleWorld-v0", 0, 200, eval_episodes=1, policy="LinearPolicy", **kwargs)
    assert record["policy"] == "LinearPolicy" and set(record["overrides"]) == {"gamma", "noise_std", "policy_kwargs"}
    assert record["final_terminated"] in (0.0, 1.0) and not record["diverged"]
    row = summarize([record])[-1]
    assert row.startswith("| dpg | LinearPolicy gamma=0.999, noise_std=0.5, policy_kwargs=") and row.endswith("seeds) |")


def test_defaults_check_cuts_training_and_test_episodes_where_asked() -> None:
    """``--max-episode-steps`` (the 5.2 protocol's 5000) reaches training and the test episodes, and the table says so."""
    from sb3_pfpn.experiments.dpg_paper.defaults_check import run_default, summarize

    kwargs = dict(policy_kwargs=dict(bounded_actor=True, features_extractor_class="TileCoding"))
    record = run_default("sb3_pfpn/PuddleWorld-v0", 0, 30, 1, "LinearPolicy", max_episode_steps=7, **kwargs)
    # one 7-step test episode: -1 per step plus at most 400 * 0.1 per step in a puddle (5000 steps would cost >= 5000)
    assert record["max_episode_steps"] == 7 and -7 * 41 <= record["final_return"] <= -1
    assert record["train_episodes"] >= 30 // 7  # training episodes were cut too
    assert "(episodes cut at 7 steps)" in summarize([record])[-1]


def test_linear_policy_starts_at_zero_and_mlp_policy_does_not() -> None:
    """LinearPolicy's weights start at 0 (zero_init, the numpy twin's start); zero_init=False and MlpPolicy keep
    torch's init."""
    env_id, tiles = "sb3_pfpn/PuddleWorld-v0", dict(features_extractor_class=TileCoding)
    linear = DPG("LinearPolicy", env_id, policy_kwargs=dict(bounded_actor=True, **tiles), seed=0).policy
    assert all(not p.any() for p in linear.parameters())
    random_init = DPG("LinearPolicy", env_id, policy_kwargs=dict(zero_init=False, **tiles), seed=0).policy
    assert any(p.abs().sum() > 0 for p in random_init.actor.parameters())
    assert any(p.abs().sum() > 0 for p in DPG("MlpPolicy", env_id, seed=0).policy.actor.parameters())
    assert linear._get_constructor_parameters()["zero_init"] is True


def test_zero_init_refuses_hidden_layers() -> None:
    """All-zero hidden layers stay symmetric and never learn: a clear error, not a silent dead network."""
    with pytest.raises(ValueError, match=r"zero_init=True .* linear actor only"):
        DPG("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(zero_init=True))


def test_linear_policy_baseline_follows_its_features() -> None:
    """``value_net_arch="auto"``: linear on tile codes (the NumPy kernel applies), an MLP on the raw
    observation (PyBullet's unbounded box), where the actor keeps PyTorch's random start too
    (``zero_init="auto"``); an explicit list or ``[]`` is taken as given, with the zero start."""
    import pybullet_envs_gymnasium  # noqa: F401  (registers the Bullet envs)

    tiled = DPG("LinearPolicy", "Pendulum-v1", seed=0)
    assert tiled.policy.value_net_arch == [] and LinearKernel.applies(tiled)
    raw = DPG("LinearPolicy", "InvertedPendulumBulletEnv-v0", seed=0)
    policy = raw.policy
    assert policy.features_extractor_class is FlattenExtractor and policy.value_net_arch == [64, 64]
    assert policy.zero_init is False and any(p.abs().sum() > 0 for p in policy.actor.parameters())
    assert any(p.abs().sum() > 0 for p in policy.value_net.parameters())
    assert DPG("LinearPolicy", "Pendulum-v1", seed=0).policy.zero_init is True
    with pytest.raises(ValueError, match="zero_init must be 'auto', True or False"):
        DPG("LinearPolicy", "Pendulum-v1", policy_kwargs=dict(zero_init="yes"))
    assert not LinearKernel.applies(raw)
    assert policy._get_constructor_parameters()["value_net_arch"] == [64, 64]  # saved as resolved
    linear = DPG("LinearPolicy", "InvertedPendulumBulletEnv-v0", policy_kwargs=dict(value_net_arch=[]), seed=0)
    assert linear.policy.value_net_arch == [] and all(not p.any() for p in linear.policy.parameters())
    tiles_mlp = DPG("LinearPolicy", "Pendulum-v1", policy_kwargs=dict(value_net_arch=[16]), seed=0)
    assert tiles_mlp.policy.value_net_arch == [16]


def test_defaults_check_labels_and_refuses_bad_kwargs(capsys: pytest.CaptureFixture[str]) -> None:
    """Runs are labelled by policy and "defaults" only without overrides; --kwargs that is not a JSON object is refused."""
    from sb3_pfpn.experiments.dpg_paper.defaults_check import main, summarize

    record = {"algo": "dpg", "env": "Pendulum-v1", "steps": 10, "seed": 0, "policy": "LinearPolicy", "overrides": {},
              "diverged": False, "final_return": -1.0}  # fmt: skip
    assert summarize([record])[-1].startswith("| dpg | LinearPolicy, defaults of 0.2 | Pendulum-v1 |")
    record["overrides"] = {"alpha_theta": "0.1"}
    assert summarize([record])[-1].startswith("| dpg | LinearPolicy alpha_theta=0.1 (the rest: 0.2 defaults) | Pendulum-v1 |")
    record["resolved"] = {}
    assert summarize([record])[-1].startswith("| dpg | LinearPolicy alpha_theta=0.1 | Pendulum-v1 |")
    for bad in ("{gamma: 1}", "[1, 2]"):
        with pytest.raises(SystemExit):
            main(["--kwargs", bad, "--envs", "Pendulum-v1", "--seeds", "0", "--steps", "1"])
        assert "--kwargs must be a JSON object" in capsys.readouterr().err
