"""Does ``DPG("MlpPolicy", env)`` with every default survive (and learn) on the standard tasks?

One run = the default model (no step size, no normalisation, no policy argument given), trained
for ``steps`` env steps, then evaluated with the deterministic actor. A
:class:`~sb3_pfpn.dpg.DivergenceError` is recorded, not raised. Records (one JSON line each) go
to a file as they finish, so an interrupted check keeps what it ran.

Command line::

    python -m sb3_pfpn.dpg.defaults_check --envs Pendulum-v1 MountainCarContinuous-v0 \\
        --seeds 0 1 2 3 4 --steps 20000 --out benchmarks/results/dpg_defaults.jsonl
"""

from __future__ import annotations

import argparse
import importlib
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from sb3_pfpn.dpg.dpg import DPG, DivergenceError

__all__ = ["ENVS", "evaluate", "run_default"]

#: The issue's four tasks; the module each id needs imported.
ENVS: dict[str, str | None] = {
    "Pendulum-v1": None,
    "MountainCarContinuous-v0": None,
    "LunarLanderContinuous-v3": None,  # needs box2d (and pygame)
    "InvertedPendulumBulletEnv-v0": "pybullet_envs_gymnasium",
}


def evaluate(model: DPG, env_id: str, episodes: int, seed: int) -> float:
    """Mean undiscounted return of the deterministic actor over ``episodes`` episodes (seeds ``seed + k``)."""
    env = gym.make(env_id)
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def run_default(env_id: str, seed: int, steps: int, eval_episodes: int = 5, **kwargs: Any) -> dict[str, Any]:
    """Train the default ``DPG("MlpPolicy", env_id, seed=seed, **kwargs)`` and evaluate it.

    :param env_id: gymnasium id (its package is imported from :data:`ENVS`)
    :param seed: run seed (evaluation episodes use seeds ``10_000 + seed + k``)
    :param steps: env steps
    :param eval_episodes: deterministic evaluation episodes after training (0: none)
    :param kwargs: overrides of DPG's defaults (none for the check itself)
    :return: the record: ``diverged``, ``n_updates``, ``final_return`` (None when diverged), ``w_norm``, ``wall_s``
    """
    th.set_num_threads(1)
    module = ENVS.get(env_id)
    if module:
        importlib.import_module(module)
    model = DPG("MlpPolicy", env_id, seed=seed, device="cpu", **kwargs)
    start = time.perf_counter()
    error = None
    try:
        model.learn(steps)
    except DivergenceError as exc:
        error = str(exc)
    wall = time.perf_counter() - start
    final = None if error or eval_episodes == 0 else evaluate(model, env_id, eval_episodes, 10_000 + seed)
    return {
        "env": env_id,
        "seed": seed,
        "steps": steps,
        "overrides": {k: repr(v) for k, v in kwargs.items()},
        "diverged": error is not None,
        "error": error,
        "n_updates": model._n_updates,
        "w_norm": float(model.policy.w.norm()) if error is None else None,
        "final_return": final,
        "eval_episodes": eval_episodes,
        "wall_s": wall,
    }


def main(argv: list[str] | None = None) -> None:
    """Run every (env, seed), appending one record per run to ``--out``."""
    from sb3_pfpn.benchmark.run import append_record, machine_info

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--out", default="benchmarks/results/dpg_defaults.jsonl")
    args = parser.parse_args(argv)
    for env_id in args.envs:
        for seed in args.seeds:
            record = {**run_default(env_id, seed, args.steps, args.eval_episodes), "machine": machine_info()}
            append_record(Path(args.out), record)
            print({k: record[k] for k in ("env", "seed", "diverged", "n_updates", "final_return", "wall_s")}, flush=True)


if __name__ == "__main__":
    main()
