"""Grid variants and job hyperparameters, and the stock reference for DISCRETE: SB3's own
MultiCategorical policy over the same bins (``BinnedActions``)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

from sb3_pfpn.benchmark import Job
from sb3_pfpn.benchmark.gridfile import GridError, check_grid, load_grid
from sb3_pfpn.benchmark.run import build_model
from sb3_pfpn.envs.binned import BinnedActions

BASE = {"algos": ["ppo"], "policies": ["gaussian", "pfpn"], "envs": ["Pendulum-v1"], "seeds": [0, 1], "timesteps": 1000}


def test_variants_add_jobs_with_their_own_keys_labels_and_settings() -> None:
    spec = check_grid(
        {
            **BASE,
            "variants": {
                "pfpn": [
                    {"hyperparams": {"ent_coef": 0.01}},
                    {"policy_kwargs": {"entropy_bonus": "mixture"}, "hyperparams": {"ent_coef": 0.003}},
                ]
            },
        }
    )
    jobs = spec.jobs()
    assert len(jobs) == 2 * (1 + 3)  # per seed: the Gaussian, PFPN and its two variants
    labels = sorted({j.label for j in jobs})
    assert labels == ["gaussian", "pfpn10", "pfpn10[ent_coef=0.003,entropy_bonus=mixture]", "pfpn10[ent_coef=0.01]"]
    assert len({j.key for j in jobs}) == len(jobs)
    variant = next(j for j in jobs if j.hyperparams == {"ent_coef": 0.01})
    assert variant.settings()["hyperparams"]["ent_coef"] == 0.01
    assert "--hyperparams" in variant.command("r.jsonl")
    # a job without hyperparameters keeps the key it always had
    assert Job("ppo", "pfpn", "Pendulum-v1", 0, 1000).key == Job("ppo", "pfpn", "Pendulum-v1", 0, 1000, hyperparams={}).key


def test_bad_variants_are_listed_before_any_job() -> None:
    data = {
        **BASE,
        "variants": {
            "discrete": [{"hyperparams": {"ent_coef": 0.01}}],
            "pfpn": [{"hyperparams": {"entcoef": 0.01}}, {"policy": "x"}],
        },
    }
    with pytest.raises(GridError) as error:
        check_grid(data)
    message = str(error.value)
    assert "'discrete' is not one of the grid's policies" in message
    assert "PPO takes no 'entcoef'" in message
    assert "variants.pfpn[1]: must be a mapping of policy_kwargs and/or hyperparams" in message


def test_the_published_exploration_grid_runs_every_remedy_next_to_the_baselines() -> None:
    spec = load_grid("exploration")
    labels = {j.label for j in spec.jobs()}
    assert {"gaussian", "discrete11", "pfpn10"} <= labels
    assert any("entropy_bonus=mixture" in label for label in labels) and any("logits_bound" in label for label in labels)


def test_binned_actions_maps_indices_to_discretes_bins() -> None:
    env = BinnedActions(gym.make("Pendulum-v1"), n_bins=11)
    check_env(env)
    assert env.action_space == gym.spaces.MultiDiscrete([11])
    np.testing.assert_allclose(env.action(np.array([0])), [-2.0])
    np.testing.assert_allclose(env.action(np.array([4])), [-0.4], atol=1e-6)
    np.testing.assert_allclose(env.action(np.array([10])), [2.0])
    with pytest.raises(ValueError, match="n_bins must be an integer >= 2"):
        BinnedActions(gym.make("Pendulum-v1"), n_bins=1)


def test_discrete_acts_exactly_as_sb3s_multicategorical_over_the_same_bins(tmp_path: Path) -> None:
    """Same seed, same settings (8 envs, VecNormalize), two PPO updates: the DISCRETE baseline and
    SB3's stock MlpPolicy on BinnedActions take the same actions -- DISCRETE is SB3's
    MultiCategorical acting in action units, nothing more."""
    obs = np.random.default_rng(0).uniform(-1, 1, (50, 3)).astype(np.float32)
    actions = {}
    for family in ("multicategorical", "discrete"):
        model, _ = build_model(Job("ppo", family, "Pendulum-v1", 0, 4096))
        model.learn(4096)
        actions[family], _ = model.predict(obs, deterministic=True)
    bins = BinnedActions(gym.make("Pendulum-v1"), n_bins=11)
    as_values = np.stack([bins.action(a) for a in actions["multicategorical"]])
    np.testing.assert_array_equal(as_values, actions["discrete"])
    assert len(np.unique(actions["discrete"])) > 1  # the policies act, not a constant
