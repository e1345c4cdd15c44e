"""The particle and TensorBoard plots on real, briefly trained PFPN models (Pendulum-v1).

The numbers behind the particle plot are checked against the models' own parameters and an
independent forward pass; the PNGs are checked to be real PNG images.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC, TD3

pytest.importorskip("matplotlib")
pytest.importorskip("tensorboard")

import matplotlib.image

from sb3_pfpn.common.callbacks import PFPNLoggerCallback
from sb3_pfpn.common.particle_head import squashed_particles
from sb3_pfpn.common.policies import PFPNActorCriticPolicy
from sb3_pfpn.plotting import (
    DEFAULT_SCALAR_TAGS,
    _grid,
    make_eval_env,
    mean_weights,
    particle_report,
    plot_particles_from_model,
    plot_tensorboard_scalars,
    to_action_units,
)
from sb3_pfpn.sac.policies import PFPNSACPolicy
from sb3_pfpn.td3.policies import PFPNTD3Policy

ROOT = Path(__file__).resolve().parents[1]
ENV = "Pendulum-v1"
N = 5
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
KWARGS = dict(n_particles=N, net_arch=[32, 32])


def assert_png(path: Path) -> None:
    """A real PNG: the signature and an image matplotlib decodes."""
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, int]:
    """PPO + PFPN trained for 512 steps with the logger callback and TensorBoard: model path, log dir, timesteps."""
    tmp = tmp_path_factory.mktemp("ppo")
    model = PPO(
        "PFPNMlpPolicy",
        ENV,
        n_steps=128,
        batch_size=64,
        n_epochs=2,
        policy_kwargs=dict(KWARGS),
        seed=0,
        tensorboard_log=str(tmp),
    )
    model.learn(512, callback=PFPNLoggerCallback())
    model.save(tmp / "ppo.zip")
    return tmp / "ppo.zip", tmp, model.num_timesteps


@pytest.fixture(scope="module", params=["sac", "td3"])
def off_policy_model(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """SAC / TD3 + PFPN trained for 150 steps: algo name, model path."""
    tmp = tmp_path_factory.mktemp(request.param)
    algo = {"sac": SAC, "td3": TD3}[request.param]
    model = algo("PFPNMlpPolicy", ENV, learning_starts=50, policy_kwargs=dict(KWARGS), seed=0)
    model.learn(150)
    model.save(tmp / "model.zip")
    return request.param, tmp / "model.zip"


def test_grid_and_action_units() -> None:
    assert _grid(1) == (1, 1) and _grid(6) == (2, 3) and _grid(8) == (3, 3) and _grid(17) == (4, 5)
    low, high = np.array([-2.0, 0.0]), np.array([2.0, 10.0])
    x = np.array([[0.0, np.arctanh(0.5)], [0.0, -100.0]])
    np.testing.assert_allclose(to_action_units(x, low, high, squashed=True), [[0.0, 1.0], [5.0, 0.0]], atol=1e-12)
    np.testing.assert_array_equal(to_action_units(x, low, high, squashed=False), x)


def test_ppo_particle_plot(ppo_run: tuple[Path, Path, int], tmp_path: Path) -> None:
    path, _, _ = ppo_run
    out = tmp_path / "figs" / "particles.png"
    report = plot_particles_from_model(path, "ppo", ENV, out=out, n_steps=150, seed=3)
    assert_png(out)
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert data["n_particles"] == N and data["action_dim"] == 1 and data["n_states"] == 150
    for when in ("before", "after"):
        for key in ("loc", "std", "position", "position_low", "position_high", "mean_weight"):
            assert [len(row) for row in data[when][key]] == [N]
        np.testing.assert_allclose(np.sum(data[when]["mean_weight"], axis=1), 1.0, atol=1e-9)

    # "before": a freshly built policy, same class, spaces and kwargs, seeded like the report's
    model = PPO.load(path, device="cpu")
    with th.random.fork_rng():
        th.manual_seed(3)
        fresh = PFPNActorCriticPolicy(model.observation_space, model.action_space, lambda _: 3e-4, **KWARGS)
    np.testing.assert_allclose(data["before"]["loc"], fresh.action_net.loc.detach().numpy(), rtol=1e-6)
    np.testing.assert_allclose(data["before"]["std"], fresh.action_net.std.detach().numpy(), rtol=1e-6)
    np.testing.assert_allclose(data["before"]["loc"], [np.linspace(-2.0, 2.0, N)], atol=1e-6)
    np.testing.assert_allclose(report.before.mean_weight, mean_weights(fresh, report.states), atol=1e-9)

    # "after": the saved parameters; on-policy positions are the raw means
    head = model.policy.action_net
    np.testing.assert_allclose(data["after"]["loc"], head.loc.detach().numpy(), rtol=1e-6)
    np.testing.assert_allclose(data["after"]["position"], data["after"]["loc"])
    np.testing.assert_allclose(data["after"]["position_high"], (head.loc + head.std).detach().numpy(), rtol=1e-6)
    assert not np.allclose(data["after"]["loc"], data["before"]["loc"], atol=1e-7)  # training moved them
    # mean weights: an independent forward pass through the logits layer on the same states
    obs = th.as_tensor(report.states, dtype=th.float32)
    with th.no_grad():
        latent = model.policy.mlp_extractor.forward_actor(model.policy.extract_features(obs))
        weights = th.softmax(head.logits_net(latent).view(-1, 1, N), dim=-1).mean(dim=0)
    np.testing.assert_allclose(data["after"]["mean_weight"], weights.numpy(), atol=1e-6)

    # the report leaves the model alone: no statistics fed, no resampling, same particles
    n_acted, weight_sum, loc = int(head.n_acted), head.weight_sum.clone(), head.loc.detach().clone()
    particle_report(model, make_eval_env(ENV), ENV, "ppo", n_steps=50, deterministic=False)
    assert int(head.n_acted) == n_acted and int(head.n_resampled) == report.resampled_total
    assert th.equal(head.weight_sum, weight_sum) and th.equal(head.loc, loc)


def test_off_policy_particle_plot(off_policy_model: tuple[str, Path], tmp_path: Path) -> None:
    algo, path = off_policy_model
    out = tmp_path / "particles.png"
    report = plot_particles_from_model(path, algo, ENV, out=out, n_steps=100, deterministic=False)
    assert_png(out)
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert data["squashed"] is True
    model = {"sac": SAC, "td3": TD3}[algo].load(path, device="cpu")
    head = model.policy.actor.head
    loc = head.loc.detach().numpy()
    np.testing.assert_allclose(data["after"]["loc"], loc, rtol=1e-6)
    # squashed positions: tanh, then SB3's linear rescaling of [-1, 1] to the Box [-2, 2]
    np.testing.assert_allclose(data["after"]["position"], 2.0 * np.tanh(loc), rtol=1e-6)
    for when in ("before", "after"):
        pos = np.array(data[when]["position"])
        assert pos.shape == (1, N) and np.all(np.abs(pos) <= 2.0)
        assert np.all(np.array(data[when]["position_low"]) < pos) and np.all(pos < np.array(data[when]["position_high"]))
        np.testing.assert_allclose(np.sum(data[when]["mean_weight"], axis=1), 1.0, atol=1e-9)
    policy_class = {"sac": PFPNSACPolicy, "td3": PFPNTD3Policy}[algo]
    fresh = policy_class(model.observation_space, model.action_space, lambda _: 3e-4, **KWARGS)
    fresh_loc, _ = squashed_particles(1, N)
    np.testing.assert_allclose(data["before"]["loc"], fresh.actor.head.loc.detach().numpy(), rtol=1e-6)
    np.testing.assert_allclose(data["before"]["loc"], fresh_loc, rtol=1e-6)
    assert report.n_states == 100


def test_rollout_reproducible_and_normalised(ppo_run: tuple[Path, Path, int], tmp_path: Path) -> None:
    path, _, _ = ppo_run
    a = plot_particles_from_model(path, "ppo", ENV, out=tmp_path / "a.png", n_steps=60, deterministic=False, seed=1)
    b = plot_particles_from_model(path, "ppo", ENV, out=tmp_path / "b.png", n_steps=60, deterministic=False, seed=1)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.after.mean_weight, b.after.mean_weight)
    # with VecNormalize statistics the recorded states are the normalised observations
    from stable_baselines3.common.vec_env import VecNormalize

    stats_env = VecNormalize(make_eval_env(ENV, seed=5))
    stats_env.reset()
    for _ in range(50):
        stats_env.step(np.array([[0.5]]))
    stats_env.save(str(tmp_path / "norm.pkl"))
    c = plot_particles_from_model(
        path, "ppo", ENV, out=tmp_path / "c.png", vecnormalize=tmp_path / "norm.pkl", n_steps=60, deterministic=False, seed=1
    )
    assert c.states[0].shape == a.states[0].shape
    raw_first = make_eval_env(ENV, seed=1).reset()
    np.testing.assert_allclose(c.states[0], stats_env.normalize_obs(raw_first)[0], rtol=1e-5)


def test_gaussian_model_is_refused(tmp_path: Path) -> None:
    PPO("MlpPolicy", ENV, n_steps=64, seed=0).save(tmp_path / "gauss.zip")
    with pytest.raises(ValueError, match="no particle head"):
        plot_particles_from_model(tmp_path / "gauss.zip", "ppo", ENV, out=tmp_path / "g.png")
    assert not (tmp_path / "g.png").exists()
    with pytest.raises(ValueError, match="Unknown algo"):
        plot_particles_from_model(tmp_path / "gauss.zip", "dqn", ENV, out=tmp_path / "g.png")


def test_tensorboard_plot(ppo_run: tuple[Path, Path, int], tmp_path: Path) -> None:
    _, logdir, timesteps = ppo_run
    out = tmp_path / "scalars.png"
    data = plot_tensorboard_scalars(logdir, out=out)
    assert_png(out)
    assert list(data) == list(DEFAULT_SCALAR_TAGS)
    for tag in DEFAULT_SCALAR_TAGS:
        ((run, (steps, values)),) = data[tag].items()
        assert run.startswith("PPO_")
        assert np.all(np.diff(steps) > 0) and steps[-1] == timesteps and np.all(np.isfinite(values))
    # four rollouts of 128 steps; no resampling yet (interval 20k); entropy at most log(n) per dimension
    assert list(data["train/dead_particles"][run][0]) == [128, 256, 384, 512]
    assert np.all(data["train/resampled_total"][run][1] == 0)
    assert np.all(data["train/weight_entropy"][run][1] <= np.log(N) + 1e-5)
    with pytest.raises(ValueError, match="None of the tags"):
        plot_tensorboard_scalars(logdir, tags=["train/no_such_tag"], out=tmp_path / "x.png")
    with pytest.raises(ValueError, match="No TensorBoard event files"):
        plot_tensorboard_scalars(tmp_path, out=tmp_path / "y.png")


def test_scripts(ppo_run: tuple[Path, Path, int], tmp_path: Path) -> None:
    path, logdir, _ = ppo_run
    out = tmp_path / "p.png"
    cmd = [sys.executable, str(ROOT / "scripts" / "plot_particles.py"), str(path), "--algo", "ppo", "--env", ENV]
    result = subprocess.run([*cmd, "--out", str(out), "--steps", "50"], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]
    assert_png(out)
    assert json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))["n_states"] == 50
    cmd = [sys.executable, str(ROOT / "scripts" / "plot_tensorboard.py"), str(logdir), "--out", str(tmp_path / "s.png")]
    result = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]
    assert_png(tmp_path / "s.png")
    assert "train/weight_entropy" in result.stdout
