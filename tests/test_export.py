"""sb3_pfpn.export: the exported deterministic actors equal ``predict(obs, deterministic=True)``.

Each algorithm's actor runs under onnxruntime and TorchScript on 1000 observations and must match
``model.predict`` within 1e-5; the pickle-free files rebuild a policy that predicts the same.
"""

from __future__ import annotations

import pickle
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import TQC, TRPO, CrossQ
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_pfpn  # noqa: F401  (the PFPN* aliases)
from sb3_pfpn import DPG
from sb3_pfpn.export import (
    deterministic_actor,
    export_onnx,
    export_torchscript,
    load_policy,
    onnx_predict,
    read_manifest,
    save_policy,
)
from sb3_pfpn.export.actor import ParticleDeterministic

pytest.importorskip("onnxruntime", reason="the export extra is not installed")
pytest.importorskip("safetensors", reason="the export extra is not installed")

pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")
TOL = 1e-5
N_OBS = 1000


class BoxEnv(gym.Env):
    """Observations in R^5, a 3-D action Box with asymmetric bounds (so unscaling and clipping matter)."""

    def __init__(self, action_shape: tuple[int, ...] = (3,)) -> None:
        self.observation_space = spaces.Box(-2.0, 2.0, (5,), np.float32)
        low = np.linspace(-1.0, -3.0, int(np.prod(action_shape)), dtype=np.float32).reshape(action_shape)
        self.action_space = spaces.Box(low, low + np.float32(2.5), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self._obs(), float(-np.sum(np.square(action))), False, False, {}

    def _obs(self) -> np.ndarray:
        # from the env's seeded generator: the space's own sample() is unseeded, so training would differ by run
        return self.np_random.uniform(-2.0, 2.0, 5).astype(np.float32)


def _model(algo: type[BaseAlgorithm], policy: str, env: Any = None) -> BaseAlgorithm:
    env = env if env is not None else BoxEnv()
    kwargs: dict[str, Any] = {"seed": 0, "device": "cpu"}
    if algo in (SAC, TD3, DDPG, TQC):
        kwargs.update(learning_starts=0, buffer_size=1000)
    if algo is PPO:
        kwargs.update(n_steps=64, batch_size=32, n_epochs=2)
    return algo(policy, env, **kwargs)


def _observations(model: BaseAlgorithm, n: int = N_OBS) -> np.ndarray:
    space = model.observation_space
    space.seed(1)
    return np.stack([space.sample() for _ in range(n)]).astype(np.float32)


#: Two particles whose logits lie this close are a tie: ONNX Runtime's and PyTorch's float32
#: matmuls may order them differently, so either particle is the right "top" answer.
TIE_GAP = 1e-4


def _top_gaps(model: BaseAlgorithm, raw: np.ndarray, vec_normalize: VecNormalize | None) -> np.ndarray | None:
    """The gap between the two largest logits per action dimension, ``(B, m)``; None for actors without particles."""
    actor = deterministic_actor(model, vec_normalize=vec_normalize)
    if not isinstance(actor.head, ParticleDeterministic) or actor.head.rule != "top":
        return None
    with th.no_grad():
        x = actor.normalizer(th.as_tensor(raw).float())
        logits = actor.head.logits_net(actor.latent(actor.features(x)))
        logits = logits.view(len(raw), actor.head.action_dim, actor.head.n_particles)
        top2 = th.topk(logits, 2, dim=-1).values
    return (top2[..., 0] - top2[..., 1]).numpy()


def assert_matches_predict(
    model: BaseAlgorithm,
    raw: np.ndarray,
    actual: np.ndarray,
    expected: np.ndarray,
    vec_normalize: VecNormalize | None = None,
) -> None:
    """``actual`` equals ``predict``'s ``expected`` within TOL, except where the "top" rule meets a tie.

    A mismatch is accepted only at an action dimension whose two largest logits are within
    ``TIE_GAP`` (then it must be rare: under 1% of the entries); anywhere else it fails.
    ``raw``: the observations as the exported actor takes them, ``(B, *obs_shape)``.
    """
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape
    off = np.abs(actual - expected).reshape(len(raw), -1) > TOL
    if not off.any():
        return
    gaps = _top_gaps(model, raw, vec_normalize)
    assert gaps is not None, f"{off.sum()} entries differ by more than {TOL} and the actor has no particle ties"
    assert np.all(gaps[off] < TIE_GAP), f"entries differ by more than {TOL} where no logits tie: gaps {gaps[off]}"
    assert off.mean() < 0.01, f"{off.sum()} of {off.size} entries sit on ties: too many to be chance"


CASES = [
    (PPO, "PFPNMlpPolicy"),
    (A2C, "PFPNMlpPolicy"),
    (SAC, "PFPNMlpPolicy"),
    (TD3, "PFPNMlpPolicy"),
    (DDPG, "PFPNMlpPolicy"),
    (TQC, "PFPNMlpPolicy"),
    (DPG, "MlpPolicy"),
    (PPO, "MlpPolicy"),
    (SAC, "MlpPolicy"),
    (TD3, "MlpPolicy"),
]


@pytest.mark.parametrize(("algo", "policy"), CASES, ids=[f"{a.__name__}-{p}" for a, p in CASES])
def test_onnx_and_torchscript_actors_equal_predict(algo: type[BaseAlgorithm], policy: str, tmp_path: Path) -> None:
    model = _model(algo, policy)
    model.learn(64)  # move the weights (and the particles) away from their initial values
    obs = _observations(model)
    expected, _ = model.predict(obs, deterministic=True)
    assert expected.shape == (N_OBS, 3)

    onnx_file = export_onnx(model, tmp_path / "actor.onnx")
    assert_matches_predict(model, obs, onnx_predict(onnx_file, obs), expected)
    assert_matches_predict(model, obs[:1], onnx_predict(onnx_file, obs[0])[None], expected[:1])  # one observation

    ts_file = export_torchscript(model, tmp_path / "actor.pt")
    with th.no_grad():
        scripted = th.jit.load(str(ts_file))(th.as_tensor(obs)).numpy()
    np.testing.assert_allclose(scripted, expected, atol=TOL, rtol=0)


RULE_CASES = [
    pytest.param(algo, rule, normalised, id=f"{algo.__name__}-{rule}-{'vecnorm' if normalised else 'raw'}")
    for algo in (PPO, TRPO, SAC, TQC, CrossQ, TD3, DPG)
    for rule in (("top",) if algo in (TD3, DPG) else ("top", "mean", "density"))
    for normalised in (False, True)
]


@pytest.mark.parametrize(("algo", "rule", "normalised"), RULE_CASES)
def test_every_deterministic_rule_exports_exactly(
    algo: type[BaseAlgorithm], rule: str, normalised: bool, tmp_path: Path
) -> None:
    """ONNX within 1e-5 of ``predict`` and TorchScript bit for bit, for each ``deterministic_action``
    rule the algorithm's PFPN policy has (TD3's actor acts with "top" only; DPG has no particles),
    with and without ``VecNormalize`` folded in."""
    env: Any = DummyVecEnv([BoxEnv])
    if normalised:
        env = VecNormalize(env, norm_obs=True, norm_reward=False, clip_obs=3.0)
    kwargs: dict[str, Any] = {"seed": 0, "device": "cpu"}
    if algo in (SAC, TD3, TQC, CrossQ):
        kwargs.update(learning_starts=0, buffer_size=1000, batch_size=32)
    elif algo is not DPG:
        kwargs.update(n_steps=64, batch_size=32)
    policy, policy_kwargs = ("MlpPolicy", {}) if algo is DPG else ("PFPNMlpPolicy", {"deterministic_action": rule})
    if algo in (PPO, TRPO):
        policy_kwargs["logits_gain"] = 1.0  # weights that differ across states, so the rules differ
    model = algo(policy, env, policy_kwargs=policy_kwargs, **kwargs)
    model.learn(128)
    raw = _observations(model, 256) * (2.0 if normalised else 1.0)  # normalised: exercises clip_obs
    obs = env.normalize_obs(raw) if normalised else raw
    if normalised:
        env.training = False
    expected, _ = model.predict(obs, deterministic=True)
    venv = env if normalised else None
    onnx_actions = onnx_predict(export_onnx(model, tmp_path / "a.onnx", vec_normalize=venv), raw)
    assert_matches_predict(model, raw, onnx_actions, expected, vec_normalize=venv)
    with th.no_grad():
        scripted = th.jit.load(str(export_torchscript(model, tmp_path / "a.pt", vec_normalize=venv)))
        np.testing.assert_array_equal(scripted(th.as_tensor(obs if not normalised else raw)).numpy(), expected)


def test_an_unknown_rule_is_refused_not_exported_as_another() -> None:
    model = _model(PPO, "PFPNMlpPolicy")
    model.policy.action_net.deterministic_action = "median"
    with pytest.raises(NotImplementedError, match="cannot export deterministic_action='median'"):
        deterministic_actor(model)


def test_the_actor_has_no_statistics_or_resampling_state() -> None:
    model = _model(PPO, "PFPNMlpPolicy")
    names = set(deterministic_actor(model).state_dict())
    assert not {n for n in names if any(k in n for k in ("weight_max", "weight_sum", "n_acted", "resample", "value"))}
    assert any(n.endswith("head.loc") for n in names)
    assert any("logits_net" in n for n in names)


def test_onnx_validates_at_opset_17_and_has_no_logsumexp(tmp_path: Path) -> None:
    import onnx

    path = export_onnx(_model(SAC, "PFPNMlpPolicy"), tmp_path / "a.onnx", opset=17)
    graph = onnx.load(str(path))
    onnx.checker.check_model(graph, full_check=True)
    assert graph.opset_import[0].version == 17
    ops = {node.op_type for node in graph.graph.node}
    assert "ArgMax" in ops and "ReduceLogSumExp" not in ops


def test_torchscript_export_traces_without_tracer_warnings(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", th.jit.TracerWarning)
        export_torchscript(_model(TD3, "PFPNMlpPolicy"), tmp_path / "a.pt")


def test_vecnormalize_statistics_and_clipping_are_folded_in(tmp_path: Path) -> None:
    venv = VecNormalize(DummyVecEnv([BoxEnv]), norm_obs=True, norm_reward=True, clip_obs=3.0)
    model = _model(PPO, "PFPNMlpPolicy", env=venv)
    model.learn(128)  # updates the running statistics
    venv.training = False
    raw = _observations(model) * 3.0  # outside the training range: exercises clip_obs
    expected, _ = model.predict(venv.normalize_obs(raw), deterministic=True)
    path = export_onnx(model, tmp_path / "n.onnx", vec_normalize=venv)
    assert_matches_predict(model, raw, onnx_predict(path, raw), expected, vec_normalize=venv)
    # without clipping the raw particle means come out; with it, they stay in the Box
    unclipped = deterministic_actor(model, vec_normalize=venv, clip_actions=False)(th.as_tensor(raw)).numpy()
    assert np.all(np.clip(unclipped, model.action_space.low, model.action_space.high) == expected)


def test_output_takes_the_action_space_shape(tmp_path: Path) -> None:
    model = _model(TD3, "MlpPolicy", env=BoxEnv(action_shape=(2, 2)))
    obs = _observations(model, 50)
    expected, _ = model.predict(obs, deterministic=True)
    assert expected.shape == (50, 2, 2)
    out = onnx_predict(export_onnx(model, tmp_path / "s.onnx"), obs)
    assert out.shape == (50, 2, 2)
    assert_matches_predict(model, obs, out, expected)


@pytest.mark.parametrize(
    ("algo", "policy"), [(PPO, "PFPNMlpPolicy"), (SAC, "PFPNMlpPolicy"), (TD3, "PFPNMlpPolicy"), (DPG, "MlpPolicy")]
)
def test_pickle_free_files_rebuild_the_policy(
    algo: type[BaseAlgorithm], policy: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    model = _model(algo, policy)
    model.learn(64)
    obs = _observations(model, 200)
    expected, _ = model.predict(obs, deterministic=True)
    folder = save_policy(model, tmp_path / "policy")
    assert sorted(p.name for p in folder.iterdir()) == ["policy.json", "policy.safetensors"]

    def no_unpickling(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("load_policy unpickled something")

    monkeypatch.setattr(pickle, "loads", no_unpickling)
    monkeypatch.setattr(pickle, "load", no_unpickling)
    monkeypatch.setattr(th, "load", no_unpickling)
    rebuilt = load_policy(folder)
    assert type(rebuilt) is type(model.policy)
    actions, _ = rebuilt.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, expected)
    for key, value in model.policy.state_dict().items():
        assert th.equal(rebuilt.state_dict()[key], value), key


def test_pickle_free_manifest_is_plain_json_with_hashes(tmp_path: Path) -> None:
    venv = VecNormalize(DummyVecEnv([BoxEnv]))
    model = _model(PPO, "PFPNMlpPolicy", env=venv)
    folder = save_policy(model, tmp_path / "p", vec_normalize=venv)
    manifest = read_manifest(folder)
    assert manifest["policy_class"] == {"__class__": "sb3_pfpn.common.policies.PFPNActorCriticPolicy"}
    assert manifest["constructor"]["n_particles"] == 10
    assert len(manifest["vec_normalize"]["mean"]["__ndarray__"]) == 5
    assert len(manifest["sha256"]) == len(manifest["tensors_sha256"]) == 64


def test_unsupported_policies_are_refused_with_the_reason() -> None:
    with pytest.raises(NotImplementedError, match=r"not supported"):
        deterministic_actor(PPO("DiscretizedMlpPolicy", BoxEnv(), device="cpu"))
