"""Does ``DPG("MlpPolicy", env)`` with every default survive (and learn) on the standard tasks?

One run = the default model (no step size, no normalisation, no policy argument given), trained
for ``steps`` env steps, then evaluated with the deterministic actor. A
``sb3_pfpn.dpg.DivergenceError`` is recorded, not raised. Records (one JSON line each) go
to a file as they finish, so an interrupted check keeps what it ran.

Command line::

    python -m sb3_pfpn.experiments.dpg_paper.defaults_check --envs Pendulum-v1 MountainCarContinuous-v0 \\
        --seeds 0 1 2 3 4 --steps 20000 --out benchmarks/results/dpg_defaults/dpg_defaults.jsonl
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_pfpn.dpg.dpg import DPG, DivergenceError

__all__ = ["ENVS", "evaluate", "run_default", "run_td3", "summarize"]

#: The issue's four tasks; the module each id needs imported.
ENVS: dict[str, str | None] = {
    "Pendulum-v1": None,
    "MountainCarContinuous-v0": None,
    "LunarLanderContinuous-v3": None,  # needs box2d (and pygame)
    "InvertedPendulumBulletEnv-v0": "pybullet_envs_gymnasium",
}


def evaluate(
    model: BaseAlgorithm,
    env_id: str,
    episodes: int,
    seed: int,
    terminated_out: list[bool] | None = None,
    max_episode_steps: int | None = None,
) -> float:
    """Mean undiscounted return of the deterministic actor over ``episodes`` episodes (seeds ``seed + k``).

    :param terminated_out: if given, one flag per episode is appended: it ended by termination (a
        goal: puddle world, mountain car), not by the time limit
    :param max_episode_steps: episode cut (None: the env's registered limit)
    """
    env = gym.make(env_id, max_episode_steps=max_episode_steps)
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
        if terminated_out is not None:
            terminated_out.append(bool(terminated))
    env.close()
    return float(np.mean(returns))


def run_default(
    env_id: str,
    seed: int,
    steps: int,
    eval_episodes: int = 5,
    policy: str = "MlpPolicy",
    max_episode_steps: int | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """Train the default ``DPG(policy, env_id, seed=seed, **kwargs)`` and evaluate it.

    :param env_id: gymnasium id (its package is imported from ``ENVS``)
    :param seed: run seed (evaluation episodes use seeds ``10_000 + seed + k``)
    :param steps: env steps
    :param eval_episodes: deterministic evaluation episodes after training (0: none)
    :param policy: ``"MlpPolicy"`` (the check itself) or ``"LinearPolicy"`` (the documented settings)
    :param max_episode_steps: episode cut of training and evaluation (None: the env's registered
        limit; the DPG paper's 5.2 protocol cuts at 5000)
    :param kwargs: overrides of DPG's defaults (none for the check itself; the documented settings
        otherwise); ``noise_std`` stands for ``action_noise=NormalActionNoise(0, noise_std)`` in the
        scaled action space, as rl_zoo3's ``noise_std``
    :return: the record: ``diverged``, ``n_updates``, ``train_episodes``, ``final_return`` (None when diverged),
        ``final_terminated`` (fraction of the evaluation episodes that ended by termination),
        ``w_norm``, ``wall_s``
    """
    th.set_num_threads(1)
    module = ENVS.get(env_id)
    if module:
        importlib.import_module(module)
    overrides = {k: repr(v) for k, v in kwargs.items()}
    if "noise_std" in kwargs:
        from stable_baselines3.common.noise import NormalActionNoise

        m = gym.make(env_id).action_space.shape[0]  # type: ignore[index]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(m), float(kwargs.pop("noise_std")) * np.ones(m))
    env = gym.make(env_id, max_episode_steps=max_episode_steps) if max_episode_steps else env_id
    model = DPG(policy, env, seed=seed, device="cpu", **kwargs)
    start = time.perf_counter()
    error = None
    try:
        model.learn(steps)
    except DivergenceError as exc:
        error = str(exc)
    wall = time.perf_counter() - start
    noise = model.action_noise
    resolved = {
        **{k: repr(getattr(model, k)) for k in ("alpha_theta", "alpha_w", "alpha_v", "normalize_critic_step", "natural")},
        "action_noise": f"{type(noise).__name__}(sigma={getattr(noise, '_sigma', None)!r})",
        "noise_dt": getattr(noise, "_dt", None),
        "features": type(model.policy.actor.features_extractor).__name__,
        "value_net_arch": list(model.policy.value_net_arch),
        "zero_init": model.policy.zero_init,
        "bounded_actor": model.policy.bounded_actor,
        "actor_bias": model.policy.actor_bias,
    }
    goal: list[bool] = []
    final = None
    if not error and eval_episodes > 0:
        final = evaluate(model, env_id, eval_episodes, 10_000 + seed, goal, max_episode_steps)
    return {
        "algo": "dpg",
        "env": env_id,
        "seed": seed,
        "steps": steps,
        "policy": policy,
        "overrides": overrides,
        "resolved": resolved,
        "max_episode_steps": max_episode_steps,
        "final_terminated": float(np.mean(goal)) if goal else None,
        "diverged": error is not None,
        "error": error,
        "n_updates": model._n_updates,
        "train_episodes": model._episode_num,
        "w_norm": float(model.policy.w.norm()) if error is None else None,
        "final_return": final,
        "eval_episodes": eval_episodes,
        "wall_s": wall,
    }


def _resolved_label(resolved: dict[str, Any]) -> str:
    """What a default run resolved to, in short: step sizes, noise, features and baseline (defaults changed over time)."""
    alphas = "/".join(resolved.get(k, "?") for k in ("alpha_theta", "alpha_w", "alpha_v"))
    noise = resolved.get("action_noise", "?")
    sigma = re.search(r"sigma=(?:array\(\[)?([0-9.e-]+)", noise)
    kind = "OU" if noise.startswith("Ornstein") else noise.split("(")[0]
    dt = resolved.get("noise_dt")
    noise_label = f"{kind} {sigma.group(1) if sigma else '?'}" + (f" dt {dt:g}" if dt is not None else "")
    parts = [f"alpha {alphas}", noise_label, resolved.get("features", "?")]
    if "value_net_arch" in resolved:
        parts.append(f"baseline {resolved['value_net_arch']}")
    if "zero_init" in resolved:
        parts.append("actor from 0" if resolved["zero_init"] else "actor from a random start")
    return ", ".join(parts)


def summarize(records: list[dict[str, Any]]) -> list[str]:
    """Markdown rows: per (algorithm, env, steps), runs, diverged runs and the final returns."""
    groups: dict[tuple[str, str, int, str], list[dict[str, Any]]] = {}
    for r in records:
        policy, overrides = r.get("policy", "MlpPolicy"), r.get("overrides") or {}
        # records without "resolved" were made with the 0.2 defaults (Gaussian noise 0.1, the paper's critic
        # steps, LinearPolicy unbounded with a bias on the raw observation)
        old = "resolved" not in r
        if r.get("algo") == "td3":
            settings = "SB3's defaults"
        elif overrides:
            settings = f"{policy} " + ", ".join(f"{k}={v}" for k, v in sorted(overrides.items()))
            settings += " (the rest: 0.2 defaults)" if old else ""
        else:
            settings = f"{policy}, defaults" + (" of 0.2" if old else f" ({_resolved_label(r['resolved'])})")
        if r.get("max_episode_steps"):
            settings += f" (episodes cut at {r['max_episode_steps']} steps)"
        groups.setdefault((r.get("algo", "dpg"), r["env"], r["steps"], settings), []).append(r)
    lines = [
        "| algorithm | settings | env | steps | seeds | diverged | final return per seed (5 deterministic episodes) "
        "| mean | evaluation episodes ended by termination (puddle world, mountain car: the goal; elsewhere a fall) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (algo, env_id, steps, settings), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["seed"])
        finals = [r["final_return"] for r in rs if r["final_return"] is not None]
        per_seed = ", ".join("diverged" if r["diverged"] else f"{r['final_return']:.1f}" for r in rs)
        mean = f"{np.mean(finals):.1f}" if finals else "-"
        seeds = [r["seed"] for r in rs]
        goals = [r["final_terminated"] for r in rs if r.get("final_terminated") is not None]
        goal = f"{np.mean(goals):.0%} ({sum(g > 0 for g in goals)} of {len(rs)} seeds)" if goals else "-"
        lines.append(
            f"| {algo} | {settings} | {env_id} | {steps} | {seeds} | {sum(r['diverged'] for r in rs)} | {per_seed} "
            f"| {mean} | {goal} |"
        )
    return lines


def run_td3(env_id: str, seed: int, steps: int, eval_episodes: int = 5) -> dict[str, Any]:
    """SB3's TD3 with its defaults (``"MlpPolicy"``, Gaussian action noise of std 0.1), evaluated as :func:`run_default`.

    TD3 is what a user would pick instead of DPG; this gives the comparison at equal steps.
    """
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    th.set_num_threads(1)
    module = ENVS.get(env_id)
    if module:
        importlib.import_module(module)
    env = gym.make(env_id)
    assert isinstance(env.action_space, gym.spaces.Box)
    m = env.action_space.shape[0]
    model = TD3("MlpPolicy", env, action_noise=NormalActionNoise(np.zeros(m), 0.1 * np.ones(m)), seed=seed, device="cpu")
    start = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - start
    final = evaluate(model, env_id, eval_episodes, 10_000 + seed)
    return {"algo": "td3", "env": env_id, "seed": seed, "steps": steps, "diverged": False, "error": None,
            "final_return": final, "eval_episodes": eval_episodes, "wall_s": wall}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    """Run every (env, seed), appending one record per run to ``--out``; ``--report`` prints the table."""
    from sb3_pfpn.benchmark.run import append_record, load_records, machine_info

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--out", default="benchmarks/results/dpg_defaults/dpg_defaults.jsonl")
    parser.add_argument("--algo", choices=["dpg", "td3"], default="dpg", help="td3: SB3's TD3 at equal steps")
    parser.add_argument("--policy", default="MlpPolicy", help="DPG policy (the check itself: MlpPolicy)")
    parser.add_argument(
        "--kwargs",
        default="{}",
        help="JSON of DPG keyword arguments replacing defaults, e.g. the documented puddle-world settings; "
        '"noise_std" sets Gaussian behaviour noise (scaled actions)',
    )
    parser.add_argument(
        "--max-episode-steps", type=int, default=None, help="episode cut (default: the env's; the DPG paper's 5.2: 5000)"
    )
    parser.add_argument("--report", action="store_true", help="print the table of --out and run nothing")
    args = parser.parse_args(argv)
    try:
        dpg_kwargs = json.loads(args.kwargs)
    except json.JSONDecodeError as exc:
        parser.error(f"--kwargs must be a JSON object of DPG keyword arguments ({exc}), e.g. '{{\"gamma\": 0.999}}'")
    if not isinstance(dpg_kwargs, dict):
        parser.error(f"--kwargs must be a JSON object, got {args.kwargs!r}")
    if args.report:
        records = load_records(Path(args.out))
        dates = sorted(r["machine"]["date"][:10] for r in records if "machine" in r)
        header = [
            f"- command: `python -m sb3_pfpn.experiments.dpg_paper.defaults_check` (records: `{Path(args.out).name}`, dates "
            f"{dates[0] if dates else '?'} to {dates[-1] if dates else '?'}); machine: "
            f"{records[0]['machine']['cpu_model'] if records and 'machine' in records[0] else '?'}, 2 shared cores",
            "",
        ]
        text = "\n".join([*header, *summarize(records), ""])
        Path(args.out).with_suffix(".md").write_text(text, encoding="utf-8")
        print(text)
        return
    for env_id in args.envs:
        for seed in args.seeds:
            if args.algo == "td3":
                result = run_td3(env_id, seed, args.steps, args.eval_episodes)
            else:
                result = run_default(
                    env_id, seed, args.steps, args.eval_episodes, args.policy, args.max_episode_steps, **dpg_kwargs
                )
            record = {**result, "machine": machine_info()}
            append_record(Path(args.out), record)
            print(
                {k: record.get(k) for k in ("algo", "env", "seed", "diverged", "n_updates", "final_return", "wall_s")},
                flush=True,
            )


if __name__ == "__main__":
    main()
