"""The lean incremental loop (``lean_loop=True``) against SB3's generic loop (``lean_loop=False``).

Both loops must take the same actions, see the same transitions and make the same updates: every
case trains two models from one seed, one per loop, and compares parameters, ``w``/``u``,
counters and the Monitor's episode statistics. The closed-form NumPy kernel (linear policies)
computes in a different order than ``DPG._update``'s torch ops, so its parameters agree to float32
rounding; ``TorchKernel`` calls ``DPG._update`` itself and must agree exactly.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecNormalize

import sb3_pfpn  # noqa: F401  (registers the envs)
from sb3_pfpn.dpg import DPG
from sb3_pfpn.dpg.incremental import LinearKernel, TorchKernel, lean_loop_applies

TILES = {"features_extractor_class": "TileCoding", "features_extractor_kwargs": {"n_tilings": 4, "n_tiles": 4}}


def _pair(
    env_id: str, steps: int, policy: str = "LinearPolicy", vec_normalize: bool = False, **kwargs: Any
) -> tuple[DPG, DPG]:
    models = []
    for lean in (True, False):
        env = make_vec_env(env_id, n_envs=1, seed=3)
        if vec_normalize:
            env = VecNormalize(env, gamma=kwargs.get("gamma", 0.99))
        m = env.action_space.shape[0]  # type: ignore[index]
        model = DPG(
            policy,
            env,
            seed=3,
            device="cpu",
            lean_loop=lean,
            action_noise=NormalActionNoise(np.zeros(m), 0.3 * np.ones(m)),
            **kwargs,
        )
        model.learn(steps)
        models.append(model)
    return models[0], models[1]


def _assert_same(lean: DPG, generic: DPG, exact: bool) -> None:
    assert lean.num_timesteps == generic.num_timesteps
    assert lean._n_updates == generic._n_updates > 0
    assert lean._episode_num == generic._episode_num
    assert [e["l"] for e in lean.ep_info_buffer] == [e["l"] for e in generic.ep_info_buffer]
    a, b = lean.policy.state_dict(), generic.policy.state_dict()
    assert a.keys() == b.keys()
    for key in a:
        if exact:
            assert th.equal(a[key], b[key]), key
        else:
            # float32 rounding of a different summation order, relative to the entry's scale
            scale = max(1.0, float(b[key].abs().max())) if b[key].is_floating_point() else 1.0
            th.testing.assert_close(a[key], b[key], rtol=1e-4, atol=2e-5 * scale, msg=key)
    assert float(generic.policy.w.abs().sum()) > 0  # the case learned something


@pytest.mark.parametrize(
    "kwargs",
    [
        {"policy_kwargs": TILES},  # the paper's linear actor, unbounded, with a bias
        {"policy_kwargs": {**TILES, "bounded_actor": True, "actor_bias": False}, "alpha_w": 1.0, "alpha_v": 1.0},
        {"policy_kwargs": {**TILES, "bounded_actor": True}, "natural": True, "normalize_critic_step": True},
        {"policy_kwargs": TILES, "variant": "copdac_gq", "normalize_critic_step": True},
        {"policy_kwargs": {**TILES, "bounded_actor": True}, "variant": "copdac_gq", "learning_starts": 37},
        {"policy_kwargs": TILES, "train_freq": 5},
    ],
    ids=["paper", "bounded-nobias", "natural-nlms", "gq-nlms", "gq-warmup", "train-freq-5"],
)
def test_linear_kernel_makes_the_generic_updates(kwargs: dict[str, Any]) -> None:
    # Pendulum-v1 ends episodes by truncation at 200 steps: 600 steps cross three episode ends
    lean, generic = _pair("Pendulum-v1", 600, **kwargs)
    assert LinearKernel.applies(lean) and lean_loop_applies(lean) and not lean_loop_applies(generic)
    _assert_same(lean, generic, exact=False)


def test_terminal_transitions_bootstrap_with_zero_in_both_loops() -> None:
    # PyBullet's inverted pendulum terminates when the pole falls: dozens of terminal transitions
    import pybullet_envs_gymnasium  # noqa: F401

    tiles = {
        "features_extractor_class": "TileCoding",
        "features_extractor_kwargs": {"n_tilings": 2, "n_tiles": 3, "low": -3.0, "high": 3.0},
    }
    lean, generic = _pair("InvertedPendulumBulletEnv-v0", 400, policy_kwargs=tiles)
    assert lean._episode_num >= 5
    _assert_same(lean, generic, exact=False)


def test_torch_kernel_is_the_generic_update_exactly() -> None:
    lean, generic = _pair("Pendulum-v1", 300, policy="MlpPolicy", policy_kwargs={"net_arch": [8], "value_net_arch": [8]})
    _assert_same(lean, generic, exact=True)


def test_vec_normalize_is_applied_as_the_replay_buffer_does() -> None:
    tiles = {
        "features_extractor_class": "TileCoding",
        "features_extractor_kwargs": {"n_tilings": 4, "n_tiles": 4, "low": -5.0, "high": 5.0},
    }
    lean, generic = _pair("Pendulum-v1", 400, vec_normalize=True, policy_kwargs=tiles)
    _assert_same(lean, generic, exact=False)


def test_callbacks_see_every_step_and_can_stop_training() -> None:
    class StopAt(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.seen: list[float] = []

        def _on_step(self) -> bool:
            self.seen.append(float(self.locals["rewards"][0]))
            assert self.locals["infos"] is not None and self.locals["dones"] is not None
            return len(self.seen) < 123

    for lean in (True, False):
        model = DPG("LinearPolicy", "Pendulum-v1", seed=0, lean_loop=lean, policy_kwargs=TILES)
        callback = StopAt()
        model.learn(1000, callback=callback)
        assert len(callback.seen) == 123 and model.num_timesteps == 123


def test_warmup_transitions_are_kept_across_learn_calls() -> None:
    models = []
    for lean in (True, False):
        model = DPG("LinearPolicy", "Pendulum-v1", seed=1, lean_loop=lean, learning_starts=150, policy_kwargs=TILES)
        model.learn(100)
        assert model._n_updates == 0
        model.learn(100, reset_num_timesteps=False)
        models.append(model)
    assert models[0]._n_updates == models[1]._n_updates == 200  # the first update replays all 151 in order
    for key, value in models[0].policy.state_dict().items():
        th.testing.assert_close(value, models[1].policy.state_dict()[key], rtol=1e-4, atol=1e-5)


def test_loop_choice_falls_back_where_the_lean_loop_does_not_apply() -> None:
    minibatch = DPG("LinearPolicy", "Pendulum-v1", incremental=False, batch_size=4, policy_kwargs=TILES)
    assert not lean_loop_applies(minibatch)
    two_envs = DPG("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=2), incremental=False, batch_size=4)
    assert not lean_loop_applies(two_envs)
    mlp = DPG("MlpPolicy", "Pendulum-v1")
    assert lean_loop_applies(mlp) and not LinearKernel.applies(mlp)
    assert isinstance(TorchKernel(mlp).act(np.zeros(3, dtype=np.float32)), np.ndarray)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_divergence_is_reported_by_the_lean_loop() -> None:
    from sb3_pfpn.dpg import DivergenceError

    model = DPG(
        "LinearPolicy",
        gym.make("Pendulum-v1"),
        alpha_w=1e6,
        alpha_v=1e6,
        alpha_theta=1e6,
        normalize_critic_step=False,
        policy_kwargs={**TILES, "bounded_actor": False},
    )
    with pytest.raises(DivergenceError, match="Reduce alpha_theta"):
        model.learn(2000)


def test_loop_benchmark_times_our_side_and_tabulates_a_ratio() -> None:
    from sb3_pfpn.experiments.cost.dpg_loop import run_ours, summarize

    records = [run_ours(lean, steps=300, warmup=100, seed=0) for lean in (True, False)]
    assert {r["loop"] for r in records} == {"lean", "generic"} and all(r["steps_per_s"] > 0 for r in records)
    assert records[0]["n_features"] == 10 * 11 * 11  # 10 tilings of (10 + 1)^2 tiles
    theirs = {"library": "mushroom_rl", "env": "port", "steps_per_s": records[0]["steps_per_s"] / 2}
    table = summarize([*records, theirs])
    assert "ours / MushroomRL" in table[0] and "| 2.00 |" in table[2]


def test_pendulum_port_follows_doyas_dynamics() -> None:
    env = gym.make("sb3_pfpn/InvertedPendulumSwingUp-v0")
    obs, _ = env.reset(seed=0)
    assert env.spec is not None and env.spec.max_episode_steps == 5000
    np.testing.assert_allclose(obs, [np.pi / 2, 0.0], rtol=1e-6)  # starts horizontal, at rest
    obs, reward, terminated, truncated, _ = env.step(np.array([0.0], dtype=np.float32))
    # from rest at theta = pi/2, gravity alone: omega' = g sin(theta) = 9.8, so omega ~ 0.098 after 0.01 s
    assert abs(obs[1] - 0.098) < 1e-3 and obs[0] > np.pi / 2 and not terminated and not truncated
    assert abs(reward - np.cos(obs[0])) < 1e-6
    for _ in range(300):
        obs, *_ = env.step(np.array([99.0], dtype=np.float32))  # capped at 5
    assert abs(obs[1]) <= 5 / 2 * np.pi + 1e-6 and -np.pi <= obs[0] < np.pi
