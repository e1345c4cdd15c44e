"""SB3's contracts, by construction, for every algorithm that takes a PFPN policy.

Every (algorithm, policy family, Box shape) case of :data:`CASES` -- PPO, A2C, TRPO, RecurrentPPO,
SAC, TD3, DDPG, TQC and CrossQ; Mlp, Cnn and MultiInput policies where the algorithm has them;
actions of shape (1,), (3,) and (2, 2) -- is held to what SB3's own tests hold its policies to:

- random-value ``load_state_dict`` / ``set_parameters`` round trips: every entry reads back what
  was loaded, and an entry left out of a partial load keeps its value;
- ``predict`` on one observation and on a batch, with the Box's shape, inside the Box;
- training on two envs at once (``n_envs > 1``) through env wrappers that pass ``check_env``;
- ``.to("cpu")`` and back (a second device where this machine has one: ``tests/test_cuda.py``);
- save, then load in a fresh process with nothing but ``import``: identical deterministic actions.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import TQC, TRPO, CrossQ, RecurrentPPO
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env

import sb3_pfpn  # noqa: F401  (aliases)

SHAPES: dict[str, tuple[int, ...]] = {"1d": (1,), "3d": (3,), "2x2": (2, 2)}
FAMILIES = ("Mlp", "Cnn", "MultiInput")


class ConformanceEnv(gym.Env):
    """A 12-step task with vector, image (36 x 36 x 3, what NatureCNN needs) or dict observations
    and a Box action of any shape on asymmetric bounds; reward ``-|a - 0.3|^2``.

    :param family: ``Mlp``, ``Cnn`` or ``MultiInput`` (which observation space)
    :param shape: the action's shape
    """

    def __init__(self, family: str = "Mlp", shape: tuple[int, ...] = (1,)) -> None:
        super().__init__()
        vector = spaces.Box(-1.0, 1.0, (4,), np.float32)
        image = spaces.Box(0, 255, (36, 36, 3), np.uint8)
        self.observation_space = {
            "Mlp": vector,
            "Cnn": image,
            "MultiInput": spaces.Dict({"vec": vector, "img": image}),
        }[family]
        self.action_space = spaces.Box(-2.0, 1.0, shape, np.float32)
        self.t = 0

    def _obs(self) -> Any:
        return self.observation_space.sample()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.observation_space.seed(seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        assert action.shape == self.action_space.shape, action.shape
        self.t += 1
        return self._obs(), -float(((action - 0.3) ** 2).sum()), False, self.t >= 12, {}


ON = dict(n_steps=8)
OFF = dict(learning_starts=8, buffer_size=200, batch_size=8, train_freq=4, gradient_steps=1)
#: algorithm -> (its constructor kwargs for a tiny run, the policy families it has)
ALGOS: dict[type[BaseAlgorithm], tuple[dict[str, Any], tuple[str, ...]]] = {
    PPO: ({**ON, "batch_size": 8, "n_epochs": 1}, FAMILIES),
    A2C: (ON, FAMILIES),
    TRPO: ({**ON, "batch_size": 8, "n_critic_updates": 1}, FAMILIES),
    RecurrentPPO: ({**ON, "batch_size": 8, "n_epochs": 1}, FAMILIES),
    SAC: (OFF, FAMILIES),
    TD3: (OFF, FAMILIES),
    DDPG: (OFF, FAMILIES),
    TQC: (OFF, FAMILIES),
    CrossQ: (OFF, ("Mlp",)),  # sb3-contrib's CrossQ has an Mlp policy only
}
CASES = [
    pytest.param(algo, family, shape, id=f"{algo.__name__}-{family}-{name}")
    for algo, (_, families) in ALGOS.items()
    for family in families
    for name, shape in SHAPES.items()
]
#: the policy net for every case: small, so the whole matrix stays quick
NET: dict[str, Any] = dict(n_particles=3, net_arch=[8])


def make_model(algo: type[BaseAlgorithm], family: str, shape: tuple[int, ...], n_envs: int = 1) -> BaseAlgorithm:
    """A seeded model of the case with a PFPN policy (``PFPN<family>Policy``)."""
    env = make_vec_env(lambda: ConformanceEnv(family, shape), n_envs=n_envs, seed=0)
    kwargs, _ = ALGOS[algo]
    policy_kwargs = dict(NET)
    if family != "Mlp":
        policy_kwargs["features_extractor_kwargs"] = dict(features_dim=16) if family == "Cnn" else dict(cnn_output_dim=16)
    if algo is RecurrentPPO:
        policy_kwargs["lstm_hidden_size"] = 8
    return algo(f"PFPN{family}Policy", env, seed=0, policy_kwargs=policy_kwargs, **kwargs)


def observations(family: str, shape: tuple[int, ...], n: int) -> Any:
    """``n`` observations of the case's env, stacked (a dict of stacks for dict observations)."""
    env = ConformanceEnv(family, shape)
    samples = [env.reset(seed=s)[0] for s in range(n)]
    if family == "MultiInput":
        return {key: np.stack([s[key] for s in samples]) for key in samples[0]}
    return np.stack(samples)


def _randomised(state: dict[str, th.Tensor], seed: int) -> dict[str, th.Tensor]:
    """Random values for every floating entry; entries sharing storage (a features extractor the
    actor and critic share appears under two names) get the same values, and integer entries of
    SB3's own modules (a BatchRenorm's step counter) keep theirs."""
    generator, drawn = th.Generator().manual_seed(seed), {}
    out = {}
    for key, value in state.items():
        if not value.is_floating_point():
            out[key] = value.clone()
            continue
        storage = (value.untyped_storage().data_ptr(), value.storage_offset(), tuple(value.shape))
        if storage not in drawn:
            drawn[storage] = th.rand(value.shape, generator=generator, dtype=value.dtype)
        out[key] = drawn[storage]
    return out


@pytest.mark.parametrize(("algo", "family", "shape"), CASES)
def test_random_parameters_read_back_as_loaded(algo: type[BaseAlgorithm], family: str, shape: tuple[int, ...]) -> None:
    model = make_model(algo, family, shape)
    policy = model.policy
    before = policy.state_dict()
    ours = [k for k in before if ".head." in k or k.startswith(("action_net.", "head."))]
    assert ours and all(before[k].is_floating_point() for k in ours), "generic SB3 tooling draws rand_like of every entry"
    # load_state_dict: every entry, then the state dict reads back exactly what was loaded
    loaded = _randomised(before, 0)  # (drawn from the live entries: shared storage is seen as such)
    policy.load_state_dict(loaded)
    after = policy.state_dict()
    changed = [k for k in loaded if not th.equal(after[k], loaded[k])]
    assert not changed, f"entries that do not read back what load_state_dict set: {changed}"
    # set_parameters with one entry left out (exact_match=False): it keeps its value, the rest change
    params = model.get_parameters()
    left_out = list(params["policy"])[-1]
    partial = _randomised({k: v for k, v in params["policy"].items() if k != left_out}, 1)
    kept = params["policy"][left_out].clone()
    model.set_parameters({"policy": partial}, exact_match=False)
    now = model.get_parameters()["policy"]
    assert th.equal(now[left_out], kept), f"{left_out} was left out but changed"
    changed = [k for k in partial if not th.equal(now[k], partial[k])]
    assert not changed, f"entries that do not read back what set_parameters set: {changed}"


@pytest.mark.filterwarnings("ignore:We recommend you to use a symmetric")  # asymmetric bounds on purpose
@pytest.mark.parametrize(("algo", "family", "shape"), CASES)
def test_predict_shapes_two_envs_and_device_round_trip(algo: type[BaseAlgorithm], family: str, shape: tuple[int, ...]) -> None:
    check_env(ConformanceEnv(family, shape))
    model = make_model(algo, family, shape, n_envs=2)
    model.learn(32)
    single = observations(family, shape, 1)
    single = {k: v[0] for k, v in single.items()} if family == "MultiInput" else single[0]
    action, _ = model.predict(single, deterministic=True)
    assert action.shape == shape and model.action_space.contains(action)
    batch = observations(family, shape, 5)
    for deterministic in (True, False):
        actions, _ = model.predict(batch, deterministic=deterministic)
        assert actions.shape == (5, *shape)
        assert all(model.action_space.contains(a) for a in actions)
    expected = model.predict(batch, deterministic=True)[0]
    model.policy.to("cpu")
    np.testing.assert_array_equal(model.predict(batch, deterministic=True)[0], expected)


FRESH_LOAD = """
import json, sys
import numpy as np
import sb3_contrib, stable_baselines3
cases = json.loads(open(sys.argv[1]).read())
out = {}
for name, (algo, path, obs) in cases.items():
    module = stable_baselines3 if hasattr(stable_baselines3, algo) else sb3_contrib
    model = getattr(module, algo).load(path, device="cpu")
    obs = np.load(obs, allow_pickle=False)
    obs = {k: obs[k] for k in obs.files} if len(obs.files) > 1 else obs[obs.files[0]]
    out[name] = model.predict(obs, deterministic=True)[0].tolist()
print(json.dumps(out))
"""


def test_save_then_load_in_a_fresh_process_predicts_the_same(tmp_path: Path, fresh_python: Callable[..., dict]) -> None:
    """Every case saved here and loaded in one fresh interpreter that imports only SB3 and contrib
    (the policies' module is imported by unpickling, as a user's ``Algo.load`` does)."""
    cases, expected = {}, {}
    for param in CASES:
        algo, family, shape = param.values
        name = str(param.id)
        model = make_model(algo, family, shape)
        batch = observations(family, shape, 4)
        model.save(tmp_path / f"{name}.zip")
        np.savez(tmp_path / f"{name}.npz", **(batch if family == "MultiInput" else {"obs": batch}))
        cases[name] = (algo.__name__, str(tmp_path / f"{name}.zip"), str(tmp_path / f"{name}.npz"))
        expected[name] = model.predict(batch, deterministic=True)[0]
    (tmp_path / "cases.json").write_text(json.dumps(cases), encoding="utf-8")
    got = fresh_python(FRESH_LOAD, str(tmp_path / "cases.json"))
    assert sorted(got) == sorted(expected)
    for name, actions in expected.items():
        np.testing.assert_array_equal(np.asarray(got[name], dtype=actions.dtype), actions, err_msg=name)


def test_counters_stay_exact_cpu_float64_through_moves_casts_and_a_device_without_float64() -> None:
    """The head's counters (``n_acted``, ``n_resampled``, ``resample_pending``) are float64 buffers
    that stay on the CPU: a cast of the policy keeps them exact beyond float32's 2^24, and a move to a
    device without float64 (MPS) -- a conversion function that refuses float64, here -- never sees them."""
    from sb3_pfpn.common.particle_head import COUNTERS

    model = make_model(TD3, "Mlp", (3,))
    head = model.policy.actor.head
    state = model.policy.state_dict()
    big = float(2**24 + 1)  # not a float32
    state["actor.head.n_acted"] = th.tensor(big, dtype=th.float64)
    model.policy.load_state_dict(state)
    model.policy.to(th.float32).half().float()

    def no_float64(tensor: th.Tensor) -> th.Tensor:
        if tensor.dtype == th.float64:
            raise TypeError("Cannot convert a MPS Tensor to float64 dtype as the MPS framework doesn't support float64")
        return tensor.clone()

    head._apply(no_float64)
    for name in COUNTERS:
        buffer = getattr(head, name)
        assert buffer.dtype == th.float64 and buffer.device.type == "cpu", name
    assert model.policy.state_dict()["actor.head.n_acted"].item() == big == head.acted_states
