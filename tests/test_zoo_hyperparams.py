"""The zoo-format hyperparameter files: every entry builds its model through rl_zoo3's own code.

Each (file, env id) entry goes through ``rl_zoo3.exp_manager.ExperimentManager.setup_experiment``
(the zoo's reading, schedule/normalisation/noise preprocessing, env creation and model
construction; nothing is learned) with the entry's real ``n_envs``, in a ``tmp_path`` log folder.
Further tests check that every key is one the zoo or the algorithm accepts, that the entries
said to be copies of the zoo's (or of the PFPN reference settings) are, and that policies take
the features extractor by name, as YAML must give it.
"""

from __future__ import annotations

import argparse
import contextlib
import inspect
import io
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet_envs_gymnasium  # noqa: F401  (registers the *BulletEnv-v0 ids)
import pytest
import yaml
from sb3_contrib import TQC
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import VecNormalize

import sb3_pfpn  # noqa: F401  (PFPN* aliases and the papers' envs)
from sb3_pfpn import DPG, PFPNActorCriticPolicy, RBFFeatures, TileCoding
from sb3_pfpn.common.features import FEATURES_EXTRACTORS, resolve_features_extractor
from sb3_pfpn.common.options import GAUSSIAN_ONLY_KWARGS, ParticleOptions
from sb3_pfpn.sac.policies import PFPNSACPolicy
from sb3_pfpn.td3.policies import PFPNTD3Policy
from sb3_pfpn.tqc.policies import PFPNTQCPolicy
from sb3_pfpn.train import PPO_REFERENCE_KWARGS

rl_zoo3 = pytest.importorskip("rl_zoo3", reason="the zoo extra is not installed")
from rl_zoo3 import exp_manager  # noqa: E402

from sb3_pfpn.zoo import add_dpg_to_zoo  # noqa: E402

HYPERPARAMS = Path(__file__).resolve().parent.parent / "zoo_hyperparams"
ZOO_HYPERPARAMS = Path(rl_zoo3.__file__).resolve().parent / "hyperparams"
#: file stem -> the algorithm class it configures.
ALGOS: dict[str, type[BaseAlgorithm]] = {
    "ppo": PPO,
    "a2c": A2C,
    "sac": SAC,
    "td3": TD3,
    "ddpg": DDPG,
    "tqc": TQC,
    "dpg": DPG,
}
#: file stem -> the PFPN policy class ``PFPNMlpPolicy`` must resolve to.
PFPN_POLICIES: dict[str, type] = {
    "ppo": PFPNActorCriticPolicy,
    "a2c": PFPNActorCriticPolicy,
    "sac": PFPNSACPolicy,
    "td3": PFPNTD3Policy,
    "ddpg": PFPNTD3Policy,
    "tqc": PFPNTQCPolicy,
}
#: Action dimensions of every env the files cover (a fixed fact, not read from the env).
ACTION_DIMS = {
    "HalfCheetahBulletEnv-v0": 6,
    "AntBulletEnv-v0": 8,
    "ReacherBulletEnv-v0": 2,
    "InvertedDoublePendulumBulletEnv-v0": 1,
    "InvertedPendulumBulletEnv-v0": 1,
    "HumanoidBulletEnv-v0": 17,
    "Pendulum-v1": 1,
    "MountainCarContinuous-v0": 1,
    "sb3_pfpn/PuddleWorld-v0": 2,
    "sb3_pfpn/ContinuousBandit-v0": 10,
    "sb3_pfpn/ContinuousBandit25-v0": 25,
    "sb3_pfpn/ContinuousBandit50-v0": 50,
}
#: Keys the zoo consumes itself (``ExperimentManager``); every other key goes to the algorithm.
ZOO_KEYS = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "normalize",
        "noise_type",
        "noise_std",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "frame_stack",
        "monitor_kwargs",
        "env_kwargs",
    }
)
#: gSDE settings: PFPN has no gSDE, so no entry may carry them.
GSDE_KEYS = frozenset({"use_sde", "sde_sample_freq", "use_sde_at_warmup"})
#: Entries whose values are rl_zoo3's entry for the same env (besides policy, gSDE, PFPN kwargs).
ZOO_COPIES: dict[str, tuple[str, ...] | None] = {  # None: every entry of the file
    "a2c": None,
    "td3": None,
    "ddpg": None,
    "tqc": None,
    "ppo": ("Pendulum-v1", "MountainCarContinuous-v0"),
    "sac": ("Pendulum-v1", "MountainCarContinuous-v0"),
}
BULLET = (
    "HalfCheetahBulletEnv-v0",
    "AntBulletEnv-v0",
    "ReacherBulletEnv-v0",
    "InvertedDoublePendulumBulletEnv-v0",
    "HumanoidBulletEnv-v0",
)
#: The PFPN reference's SAC settings (Bullet tasks) the sac.yml Bullet entries claim.
SAC_REFERENCE = {"learning_rate": 3e-4, "buffer_size": 1_000_000, "batch_size": 256, "train_freq": 1, "gradient_steps": 1}


def load(path: Path) -> dict[str, dict[str, Any]]:
    """One YAML file, anchors and merge keys resolved, as the zoo reads it (``yaml.safe_load``).

    :param path: the file
    :return: env id -> entry
    """
    with path.open(encoding="utf-8") as f:
        return yaml.safe_load(f)


def zoo_eval(text: str) -> Any:
    """Evaluate a YAML string (``policy_kwargs``, ``normalize``) in rl_zoo3's exp_manager namespace, as the zoo does.

    :param text: the string from the YAML
    :return: its value
    """
    return eval(text, vars(exp_manager))  # the zoo's own convention, on our own files


def policy_kwargs_of(entry: dict[str, Any]) -> dict[str, Any]:
    """An entry's ``policy_kwargs`` as a dict (``{}`` when absent).

    :param entry: one YAML entry
    :return: the keyword arguments
    """
    raw = entry.get("policy_kwargs", {})
    return zoo_eval(raw) if isinstance(raw, str) else dict(raw)


ENTRIES = [pytest.param(algo, env_id, id=f"{algo}-{env_id}") for algo in ALGOS for env_id in load(HYPERPARAMS / f"{algo}.yml")]


@pytest.fixture(scope="module", autouse=True)
def _dpg_in_zoo() -> None:
    """``dpg`` in rl_zoo3's algorithm table (the package's zoo entry points do the same)."""
    add_dpg_to_zoo()


def test_every_file_and_env_is_covered() -> None:
    """Each algorithm's file exists and covers the benchmark tasks where the algorithm fits."""
    for algo in ALGOS:
        assert (HYPERPARAMS / f"{algo}.yml").is_file(), algo
    quick = {"Pendulum-v1", "MountainCarContinuous-v0"}
    for algo in ("ppo", "sac", "td3", "ddpg", "tqc"):
        assert set(load(HYPERPARAMS / f"{algo}.yml")) == set(BULLET) | quick, algo
    # the zoo has A2C entries only for these Bullet tasks
    assert set(load(HYPERPARAMS / "a2c.yml")) == {"HalfCheetahBulletEnv-v0", "AntBulletEnv-v0", "ReacherBulletEnv-v0"} | quick
    assert {"Pendulum-v1", "MountainCarContinuous-v0", "sb3_pfpn/PuddleWorld-v0"} <= set(load(HYPERPARAMS / "dpg.yml"))


@pytest.mark.parametrize(("algo", "env_id"), ENTRIES)
def test_keys_are_accepted(algo: str, env_id: str) -> None:
    """Every key is a zoo key or a parameter of the algorithm's ``__init__``; no gSDE, no Gaussian-only kwargs."""
    entry = load(HYPERPARAMS / f"{algo}.yml")[env_id]
    params = set(inspect.signature(ALGOS[algo].__init__).parameters) - {"self", "env", "_init_setup_model"}
    unknown = set(entry) - ZOO_KEYS - params
    assert not unknown, f"{algo}.yml[{env_id}]: unknown keys {sorted(unknown)}"
    assert {"n_timesteps", "policy"} <= set(entry)
    assert not GSDE_KEYS & set(entry)
    kwargs = policy_kwargs_of(entry)
    assert not GAUSSIAN_ONLY_KWARGS & set(kwargs)
    if algo == "dpg":
        assert entry["policy"] in DPG.policy_aliases
    else:
        assert entry["policy"] == "PFPNMlpPolicy"
        assert kwargs["n_particles"] == 10  # every PFPN entry names it (the reference's setting)
    if "noise_type" in entry:
        assert "noise_std" in entry


def build(algo: str, env_id: str, log_folder: Path) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """Build one entry's model with the zoo's own processing, as ``python -m rl_zoo3.train`` does before ``learn``.

    :param algo: the file stem (``ppo``, ..., ``dpg``)
    :param env_id: the entry
    :param log_folder: the zoo's ``--log-folder``
    :return: the model and the zoo's saved (unprocessed) hyperparameters
    """
    manager = exp_manager.ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(log_folder),
        eval_freq=0,  # no separate evaluation env
        seed=0,
        verbose=0,
        device="cpu",
        config=str(HYPERPARAMS / f"{algo}.yml"),
    )
    with contextlib.redirect_stdout(io.StringIO()):  # the zoo prints every hyperparameter
        result = manager.setup_experiment()
    assert result is not None
    return result


def head_of(model: BaseAlgorithm) -> Any:
    """The PFPN particle head of an on- or off-policy model."""
    policy = model.policy
    return policy.action_net if isinstance(policy, PFPNActorCriticPolicy) else policy.actor.head


@pytest.mark.parametrize(("algo", "env_id"), ENTRIES)
def test_entry_builds_with_the_zoo(algo: str, env_id: str, tmp_path: Path) -> None:
    """The zoo builds the entry's model: algorithm, policy, particles, action space, values, wrappers."""
    entry = load(HYPERPARAMS / f"{algo}.yml")[env_id]
    kwargs = policy_kwargs_of(entry)
    model, saved = build(algo, env_id, tmp_path)
    try:
        assert type(model) is ALGOS[algo]
        assert saved["policy"] == entry["policy"]
        if algo == "dpg":
            assert type(model.policy) is DPG.policy_aliases[entry["policy"]]
            extractor = resolve_features_extractor(kwargs.get("features_extractor_class", FlattenExtractor))
            assert type(model.policy.actor.features_extractor) is extractor
            assert type(model.policy.value_net.features_extractor) is extractor
        else:
            assert isinstance(model.policy, PFPN_POLICIES[algo])
            n_particles = kwargs.get("n_particles", ParticleOptions().n_particles)
            assert model.policy.n_particles == n_particles
            assert tuple(head_of(model).loc.shape) == (ACTION_DIMS[env_id], n_particles)

        reference = gym.make(env_id)
        assert model.action_space == reference.action_space
        reference.close()
        assert model.action_space.shape == (ACTION_DIMS[env_id],)
        assert model.n_envs == entry.get("n_envs", 1)

        # scalar hyperparameters reach the model unchanged (schedules and objects are skipped)
        compared = []
        for key, value in entry.items():
            current = getattr(model, key, None)
            if key in ZOO_KEYS or not isinstance(value, (bool, int, float, str)) or not isinstance(current, type(value)):
                continue
            assert current == value, f"{key}: model has {current!r}, YAML says {value!r}"
            compared.append(key)
        if "learning_rate" in entry:  # a constant or the zoo's linear schedule "lin_<initial>"
            value = entry["learning_rate"]
            initial = float(value.split("_")[1]) if isinstance(value, str) else value
            assert model.lr_schedule(1.0) == pytest.approx(initial)
            assert model.lr_schedule(0.5) == pytest.approx(initial / 2 if isinstance(value, str) else initial)
            compared.append("learning_rate")
        assert compared, "no hyperparameter was compared"

        normalize = entry.get("normalize", False)
        vec_normalize = model.get_vec_normalize_env()
        if normalize:
            assert isinstance(vec_normalize, VecNormalize)
            expected = zoo_eval(normalize) if isinstance(normalize, str) else {}
            assert vec_normalize.norm_obs == expected.get("norm_obs", True)
            assert vec_normalize.norm_reward == expected.get("norm_reward", True)
            assert vec_normalize.gamma == entry.get("gamma", 0.99)
        else:
            assert vec_normalize is None

        if "noise_type" in entry:
            noise_class = NormalActionNoise if entry["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
            assert type(model.action_noise) is noise_class
            np.testing.assert_allclose(model.action_noise._sigma, np.full(ACTION_DIMS[env_id], entry["noise_std"]))

        # the built policy acts in the env the zoo made
        obs = model.env.reset()
        actions, _ = model.predict(obs, deterministic=True)
        assert actions.shape == (model.n_envs, ACTION_DIMS[env_id])
        assert all(model.action_space.contains(a.astype(model.action_space.dtype)) for a in actions)
    finally:
        model.env.close()


@pytest.mark.parametrize("algo", list(ZOO_COPIES))
def test_zoo_copies_match_the_zoo(algo: str) -> None:
    """Entries said to be copied from rl_zoo3 equal its entry, apart from the documented changes.

    Documented changes: ``policy`` (PFPNMlpPolicy), gSDE keys dropped, Gaussian-only policy
    kwargs dropped, ``n_particles`` added.
    """
    ours, zoo = load(HYPERPARAMS / f"{algo}.yml"), load(ZOO_HYPERPARAMS / f"{algo}.yml")
    for env_id in ZOO_COPIES[algo] or tuple(ours):
        mine, theirs = ours[env_id], zoo[env_id]
        skip = {"policy", "policy_kwargs"} | GSDE_KEYS
        assert {k: v for k, v in mine.items() if k not in skip} == {k: v for k, v in theirs.items() if k not in skip}, env_id
        expected = {k: v for k, v in policy_kwargs_of(theirs).items() if k not in GAUSSIAN_ONLY_KWARGS}
        assert {k: v for k, v in policy_kwargs_of(mine).items() if k != "n_particles"} == expected, env_id


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_bullet_entries_use_the_reference_settings(algo: str) -> None:
    """PPO/SAC Bullet entries carry the PFPN reference settings, and the zoo's budget for the env."""
    ours, zoo = load(HYPERPARAMS / f"{algo}.yml"), load(ZOO_HYPERPARAMS / f"{algo}.yml")
    reference = PPO_REFERENCE_KWARGS if algo == "ppo" else SAC_REFERENCE
    from_zoo = ("n_timesteps", "normalize") if algo == "ppo" else ("n_timesteps", "normalize", "learning_starts")
    for env_id in BULLET:
        entry = ours[env_id]
        assert {k: entry[k] for k in reference} == reference, env_id
        for key in from_zoo:
            assert entry.get(key) == zoo[env_id].get(key), (env_id, key)
        kwargs = policy_kwargs_of(entry)
        assert kwargs["activation_fn"] is exp_manager.nn.ReLU
        assert kwargs["net_arch"] == (dict(pi=[256, 256], vf=[256, 256]) if algo == "ppo" else [256, 256])


# ----- features extractors by name ---------------------------------------------------------------


def test_resolve_features_extractor() -> None:
    """Names, dotted paths and classes resolve to the class; the table holds the three extractors."""
    assert {"TileCoding": TileCoding, "RBFFeatures": RBFFeatures, "FlattenExtractor": FlattenExtractor} == FEATURES_EXTRACTORS
    for name, cls in FEATURES_EXTRACTORS.items():
        assert resolve_features_extractor(name) is cls
        assert resolve_features_extractor(cls) is cls
    assert resolve_features_extractor("sb3_pfpn.common.features.RBFFeatures") is RBFFeatures
    assert resolve_features_extractor("stable_baselines3.common.torch_layers.NatureCNN").__name__ == "NatureCNN"


def test_resolve_features_extractor_errors() -> None:
    """An unknown name lists the valid ones; a bad path or a non-extractor is refused."""
    with pytest.raises(
        ValueError, match=r"Unknown features_extractor_class 'TileCodeing'.*FlattenExtractor.*RBFFeatures.*TileCoding"
    ):
        resolve_features_extractor("TileCodeing")
    with pytest.raises(ValueError, match="does not import"):
        resolve_features_extractor("sb3_pfpn.common.features.NoSuchFeatures")
    with pytest.raises(ValueError, match="does not import"):
        resolve_features_extractor("no_such_package.Features")
    with pytest.raises(TypeError, match="BaseFeaturesExtractor subclass"):
        resolve_features_extractor("torch.nn.Linear")
    with pytest.raises(ValueError, match="Unknown features_extractor_class"):
        DPG("LinearPolicy", "Pendulum-v1", policy_kwargs=dict(features_extractor_class="Tiles"))


def test_dpg_takes_the_extractor_by_name_and_saves(tmp_path: Path) -> None:
    """A DPG model given ``'TileCoding'`` equals one given the class, and saves and loads."""
    features = dict(features_extractor_kwargs=dict(n_tilings=4, n_tiles=4))
    by_name = DPG("LinearPolicy", "Pendulum-v1", policy_kwargs=dict(features_extractor_class="TileCoding", **features), seed=3)
    by_class = DPG("LinearPolicy", "Pendulum-v1", policy_kwargs=dict(features_extractor_class=TileCoding, **features), seed=3)
    extractor = by_name.policy.actor.features_extractor
    assert type(extractor) is TileCoding and extractor.features_dim == 4 * 5**3
    assert by_name.policy.n_actor_params == by_class.policy.n_actor_params == 4 * 5**3  # LinearPolicy: no actor bias
    obs = np.stack([by_name.observation_space.sample() for _ in range(8)])
    np.testing.assert_array_equal(by_name.predict(obs)[0], by_class.predict(obs)[0])

    by_name.learn(50)
    by_name.save(tmp_path / "dpg")
    loaded = DPG.load(tmp_path / "dpg", env=by_name.env, device="cpu")
    assert type(loaded.policy.actor.features_extractor) is TileCoding
    np.testing.assert_array_equal(loaded.predict(obs)[0], by_name.predict(obs)[0])
    by_name.env.close()
    by_class.env.close()
