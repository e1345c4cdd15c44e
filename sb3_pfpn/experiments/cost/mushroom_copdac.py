"""MushroomRL's side of :mod:`sb3_pfpn.experiments.cost.dpg_loop`, run by MushroomRL's own interpreter.

It imports nothing from ``sb3_pfpn`` as a package (MushroomRL 1.10.2 pins its own NumPy and
torch, so it lives in a side virtualenv): the pendulum port is loaded from its file. Prints one
JSON object: env steps per second of ``Core.learn(n_steps, n_steps_per_fit=1)`` with
``COPDAC_Q`` (a linear actor and baseline on the same tile coding, a Gaussian behaviour policy).

Usage (what ``dpg_loop`` runs)::

    /path/to/mushroom-venv/bin/python mushroom_copdac.py --env port|own --steps N --warmup N --seed S
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from mushroom_rl.algorithms.actor_critic import COPDAC_Q  # type: ignore[import-not-found]
from mushroom_rl.approximators import Regressor  # type: ignore[import-not-found]
from mushroom_rl.approximators.parametric import LinearApproximator  # type: ignore[import-not-found]
from mushroom_rl.core import Core, Environment, MDPInfo  # type: ignore[import-not-found]
from mushroom_rl.environments import InvertedPendulum  # type: ignore[import-not-found]
from mushroom_rl.features import Features  # type: ignore[import-not-found]
from mushroom_rl.features.tiles import Tiles  # type: ignore[import-not-found]
from mushroom_rl.policy import GaussianPolicy  # type: ignore[import-not-found]
from mushroom_rl.utils import spaces  # type: ignore[import-not-found]
from mushroom_rl.utils.parameters import Parameter  # type: ignore[import-not-found]

PENDULUM = Path(__file__).resolve().parents[2] / "envs" / "pendulum.py"


def _port() -> Any:
    """``InvertedPendulumSwingUpEnv`` from its file (no ``sb3_pfpn`` import)."""
    spec = importlib.util.spec_from_file_location("_pendulum_port", PENDULUM)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.InvertedPendulumSwingUpEnv()


class GymPendulum(Environment):
    """MushroomRL's environment interface on the gymnasium port (horizon 5000, gamma 0.99)."""

    def __init__(self, seed: int) -> None:
        self.env = _port()
        self._seed: int | None = seed
        obs, act = self.env.observation_space, self.env.action_space
        info = MDPInfo(
            spaces.Box(obs.low.astype(np.float64), obs.high.astype(np.float64)),
            spaces.Box(act.low.astype(np.float64), act.high.astype(np.float64)),
            0.99,
            5000,
            self.env.dt,
        )
        super().__init__(info)

    def reset(self, state: Any = None) -> np.ndarray:
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        return obs.astype(np.float64)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, dict]:
        obs, reward, terminated, _, _ = self.env.step(action)
        return obs.astype(np.float64), float(reward), bool(terminated), {}


def main() -> None:
    """Time ``Core.learn`` and print the JSON record."""
    import mushroom_rl  # type: ignore[import-not-found]

    parser = argparse.ArgumentParser()
    parser.add_argument("--env", choices=["port", "own"], default="port")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--warmup", type=int, default=1_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-tilings", type=int, default=10)
    parser.add_argument("--n-tiles", type=int, default=10)
    args = parser.parse_args()
    np.random.seed(args.seed)
    mdp = GymPendulum(args.seed) if args.env == "port" else InvertedPendulum(horizon=5000)
    n = args.n_tilings
    low, high = mdp.info.observation_space.low, mdp.info.observation_space.high
    phi = Features(tilings=Tiles.generate(n, [args.n_tiles] * len(low), low, high + 1e-3))
    mu = Regressor(LinearApproximator, input_shape=(phi.size,), output_shape=mdp.info.action_space.shape)
    policy = GaussianPolicy(mu, 0.1 * np.eye(1))
    agent = COPDAC_Q(
        mdp.info,
        policy,
        mu,
        Parameter(5e-3 / n),
        Parameter(0.5 / n),
        Parameter(0.5 / n),
        value_function_features=phi,
        policy_features=phi,
    )
    core = Core(agent, mdp)
    core.learn(n_steps=args.warmup, n_steps_per_fit=1, quiet=True)
    start = time.perf_counter()
    core.learn(n_steps=args.steps, n_steps_per_fit=1, quiet=True)
    wall = time.perf_counter() - start
    print(
        json.dumps(
            {
                "library": "mushroom_rl",
                "version": mushroom_rl.__version__,
                "numpy": np.__version__,
                "env": args.env,
                "steps": args.steps,
                "wall_s": wall,
                "steps_per_s": args.steps / wall,
                "n_features": int(phi.size),
                "theta_norm": float(np.linalg.norm(mu.get_weights())),
            }
        )
    )


if __name__ == "__main__":
    main()
