"""Save -> load in a fresh process with plain ``Algo.load``; seeded runs are identical."""

from __future__ import annotations

import json
import textwrap
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C, PPO

import sb3_pfpn  # noqa: F401

OBS = np.random.default_rng(0).normal(size=(16, 3)).astype(np.float32)  # Pendulum-v1 observations

# Runs in a fresh interpreter: no sb3_pfpn import, no custom_objects.
LOADER = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from stable_baselines3 import A2C, PPO
    algo = {"PPO": PPO, "A2C": A2C}[sys.argv[1]]
    model = algo.load(sys.argv[2])
    obs = np.array(json.loads(sys.argv[3]), dtype=np.float32)
    head = model.policy.action_net
    print(json.dumps({
        "policy": type(model.policy).__module__ + "." + type(model.policy).__name__,
        "actions": model.predict(obs, deterministic=True)[0].tolist(),
        "loc": head.loc.detach().tolist(),
        "log_std": head.log_std.detach().tolist(),
        "weight_max": head.weight_max.tolist(),
        "weight_sum": head.weight_sum.tolist(),
        "n_acted": int(head.n_acted),
        "n_resampled": int(head.n_resampled),
        "pending": bool(head.resample_pending),
        "opt_state": len(model.policy.optimizer.state),
    }))
    """
)


@pytest.mark.parametrize("algo", [PPO, A2C])
def test_save_load_in_a_fresh_process(algo: type, tmp_path: Path, fresh_python: Callable[..., dict]) -> None:
    kwargs = dict(n_steps=32, batch_size=32) if algo is PPO else dict(n_steps=8)
    model = algo("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(n_particles=6, resample_interval=40), seed=1, **kwargs)
    with th.no_grad():
        model.policy.action_net.logits_net.bias[2] = -40.0  # force a resampling during learn
    model.learn(128)
    head = model.policy.action_net
    assert int(head.n_resampled) >= 1 and int(head.n_acted) > 0  # the statistics are non-trivial
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = fresh_python(LOADER, algo.__name__, str(path), json.dumps(OBS.tolist()))
    assert loaded["policy"] == "sb3_pfpn.common.policies.PFPNActorCriticPolicy"
    np.testing.assert_array_equal(np.array(loaded["actions"], dtype=np.float32), model.predict(OBS, deterministic=True)[0])
    for key in ("loc", "log_std", "weight_max", "weight_sum"):
        np.testing.assert_array_equal(np.array(loaded[key], dtype=np.float32), getattr(head, key).detach().numpy())
    assert loaded["n_acted"] == int(head.n_acted) and loaded["n_resampled"] == int(head.n_resampled)
    assert loaded["pending"] == bool(head.resample_pending)
    assert loaded["opt_state"] == len(model.policy.optimizer.state) > 0


def test_policy_save_load_keeps_pfpn_kwargs(tmp_path: Path) -> None:
    model = PPO("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(n_particles=4, learn_std=False, resample=False))
    model.policy.save(tmp_path / "policy.pth")
    policy = type(model.policy).load(tmp_path / "policy.pth")
    assert policy.n_particles == 4 and not policy.particle_options.learn_std and not policy.particle_options.resample
    assert "action_net.log_std" not in dict(policy.named_parameters())  # a buffer: not trained
    assert "action_net.log_std" in policy.state_dict()
    th.testing.assert_close(policy.action_net.loc, model.policy.action_net.loc)


def run(seed: int) -> dict[str, th.Tensor]:
    model = PPO(
        "PFPNMlpPolicy",
        "Pendulum-v1",
        n_steps=64,
        batch_size=32,
        n_epochs=2,
        seed=seed,
        policy_kwargs=dict(resample_interval=64),
    )
    with th.no_grad():
        model.policy.action_net.logits_net.bias[5] = -40.0  # the run includes a random resampling
    model.learn(256)
    assert int(model.policy.action_net.n_resampled) >= 1
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_seeded_runs_are_identical() -> None:
    first, second, other = run(3), run(3), run(4)
    for key in first:
        assert th.equal(first[key], second[key]), key
    assert not all(th.equal(first[k], other[k]) for k in first)
