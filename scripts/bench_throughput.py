"""``learn()`` throughput and ``predict()`` latency: SB3's Gaussian ``MlpPolicy`` vs ``PFPNMlpPolicy``.

BENCHMARKS.md §1 (cost). ``--algo`` picks PPO, SAC or TD3. Every config runs the same
hyperparameters (the PFPN reference's Bullet settings) in one process with
``torch.set_num_threads(1)``.
Runs are alternated: round ``r`` runs every config once (Gaussian, PFPN n=10, 35, 100, ...),
``--repeats`` rounds in all, so slow drifts of the machine hit every config alike. A run is
a fresh model (seed ``--seed + r``, the same for all configs of a round) that first learns
``--warmup`` steps untimed (one rollout and one update: allocations, first backward), then
``model.learn(--timesteps, reset_num_timesteps=False)`` is timed with ``time.perf_counter``.
After it, ``predict()`` of one observation is timed ``--predict-calls`` times (deterministic
and stochastic). Results: ``<out>/throughput_<algo>_<env>.json`` (every raw timing, machine,
versions, command) and ``<out>/throughput_<algo>_<env>.md`` (table).

Examples::

    python scripts/bench_throughput.py --env HalfCheetahBulletEnv-v0 HumanoidBulletEnv-v0 --particles 10 35 100
    python scripts/bench_throughput.py --algo sac --particles 10 --timesteps 1500 --warmup 400
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet_envs_gymnasium  # noqa: F401  (registers the Bullet envs)
import torch as th
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise

from sb3_pfpn.benchmark.run import machine_info
from sb3_pfpn.train import PPO_REFERENCE_KWARGS

#: PPO settings shared by every config (PFPN.md §6, the reference's Bullet PPO); SB3 defaults otherwise
#: (clip_range 0.2, ent_coef 0.0, vf_coef 0.5, normalize_advantage True, ortho_init True), one env.
PPO_KWARGS: dict[str, Any] = dict(PPO_REFERENCE_KWARGS)
#: SAC settings (the reference's Bullet SAC: batch 256, one gradient step per env step); buffer kept at 1e5.
SAC_KWARGS: dict[str, Any] = {
    "batch_size": 256,
    "buffer_size": 100_000,
    "learning_rate": 3e-4,
    "learning_starts": 200,
    "train_freq": 1,
    "gradient_steps": 1,
}
#: TD3 settings: as SAC's, plus Gaussian action noise of std 0.1 (added in ``run_once``).
TD3_KWARGS: dict[str, Any] = dict(SAC_KWARGS)
#: algorithm name -> (class, hyperparameters, network settings); ``activation_fn`` is ``th.nn.ReLU``.
ALGOS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any], dict[str, Any]]] = {
    "ppo": (PPO, PPO_KWARGS, {"net_arch": {"pi": [256, 256], "vf": [256, 256]}}),
    "sac": (SAC, SAC_KWARGS, {"net_arch": [256, 256]}),
    "td3": (TD3, TD3_KWARGS, {"net_arch": [256, 256]}),
}


@dataclass(frozen=True)
class Config:
    """One benchmarked policy.

    :param name: label in the tables (``gaussian``, ``pfpn10``, ...)
    :param policy: SB3 policy alias
    :param policy_kwargs: extra policy arguments on top of the network settings in :data:`ALGOS`
    """

    name: str
    policy: str
    policy_kwargs: dict[str, Any] = field(default_factory=dict)


def make_configs(particles: list[int]) -> list[Config]:
    """Gaussian first, then one PFPN config per particle count."""
    return [Config("gaussian", "MlpPolicy")] + [Config(f"pfpn{n}", "PFPNMlpPolicy", {"n_particles": n}) for n in particles]


def predict_latency_us(model: BaseAlgorithm, obs: np.ndarray, calls: int, deterministic: bool) -> list[float]:
    """Wall time of ``model.predict(obs)`` for one observation, ``calls`` times, in microseconds."""
    for _ in range(20):  # warm-up
        model.predict(obs, deterministic=deterministic)
    times = []
    for _ in range(calls):
        start = time.perf_counter_ns()
        model.predict(obs, deterministic=deterministic)
        times.append((time.perf_counter_ns() - start) / 1e3)
    return times


def run_once(
    algo: str, env_id: str, config: Config, seed: int, timesteps: int, warmup: int, predict_calls: int
) -> dict[str, Any]:
    """One fresh model: untimed warm-up, timed ``learn(timesteps)``, then ``predict()`` latencies.

    :return: raw timings of the run
    """
    env = gym.make(env_id)
    algo_class, algo_kwargs, net_kwargs = ALGOS[algo]
    policy_kwargs = dict(net_kwargs, activation_fn=th.nn.ReLU, **config.policy_kwargs)
    extra: dict[str, Any] = {}
    if algo == "td3":
        m = env.action_space.shape[0]
        extra["action_noise"] = NormalActionNoise(np.zeros(m), 0.1 * np.ones(m))
    model = algo_class(
        config.policy, env, policy_kwargs=policy_kwargs, seed=seed, verbose=0, device="cpu", **algo_kwargs, **extra
    )
    start = time.perf_counter()
    model.learn(warmup)
    warmup_s = time.perf_counter() - start
    steps_before = model.num_timesteps
    load_before = os.getloadavg()[0]
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(timesteps, reset_num_timesteps=False)
    learn_s, learn_cpu_s = time.perf_counter() - wall, time.process_time() - cpu
    steps = model.num_timesteps - steps_before
    obs, _ = env.reset(seed=seed)
    det = predict_latency_us(model, obs, predict_calls, deterministic=True)
    sto = predict_latency_us(model, obs, predict_calls, deterministic=False)
    env.close()
    return {
        "config": config.name,
        "seed": seed,
        "warmup_steps": steps_before,
        "warmup_s": warmup_s,
        "steps": steps,
        "learn_s": learn_s,
        "learn_cpu_s": learn_cpu_s,
        "steps_per_s": steps / learn_s,
        "steps_per_cpu_s": steps / learn_cpu_s,
        # 1-min load average before the timed part (this run itself counts ~1): flags runs that shared the CPUs.
        "loadavg_1min_before": load_before,
        "predict_det_median_us": statistics.median(det),
        "predict_stoch_median_us": statistics.median(sto),
        "predict_det_us": [round(t, 2) for t in det],
        "predict_stoch_us": [round(t, 2) for t in sto],
    }


def summarize(runs: list[dict[str, Any]], configs: list[Config]) -> list[dict[str, Any]]:
    """Per config: median and min-max steps/s, ratio of medians to Gaussian, paired per-round ratios, latencies."""
    by_config = {c.name: [r for r in runs if r["config"] == c.name] for c in configs}
    base = by_config["gaussian"]
    base_median = statistics.median(r["steps_per_s"] for r in base)
    rows = []
    for config in configs:
        rs = by_config[config.name]
        sps = [r["steps_per_s"] for r in rs]
        # Rounds pair the runs: run i of every config shares seed and time slot.
        paired = [r["steps_per_s"] / b["steps_per_s"] for r, b in zip(rs, base, strict=True)]
        rows.append(
            {
                "config": config.name,
                "n_particles": config.policy_kwargs.get("n_particles"),
                "runs": len(rs),
                "median_steps_per_s": statistics.median(sps),
                "min_steps_per_s": min(sps),
                "max_steps_per_s": max(sps),
                "ratio_of_medians": statistics.median(sps) / base_median,
                "median_steps_per_cpu_s": statistics.median(r["steps_per_cpu_s"] for r in rs),
                "paired_ratio_min": min(paired),
                "paired_ratio_max": max(paired),
                "predict_det_median_us": statistics.median(t for r in rs for t in r["predict_det_us"]),
                "predict_stoch_median_us": statistics.median(t for r in rs for t in r["predict_stoch_us"]),
            }
        )
    return rows


def markdown(
    algo: str, env_id: str, args: argparse.Namespace, info: dict[str, Any], rows: list[dict[str, Any]], loads: list[float]
) -> str:
    """The results table with the command, machine, versions and settings above it."""
    lines = [
        f"# {algo.upper()} throughput on {env_id}: Gaussian `MlpPolicy` vs `PFPNMlpPolicy`",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}",
        f"- machine: {info['cpu_model']}, {info['cpu_count']} cores, {info['platform']}; torch.set_num_threads(1)",
        f"- versions: python {info['python']}, torch {info['torch']}, stable-baselines3 {info['stable_baselines3']}, "
        f"gymnasium {info['gymnasium']}, sb3_pfpn {info['sb3_pfpn']}",
        f"- protocol: {args.repeats} alternated rounds over the configs; each run a fresh model (seed {args.seed}+round), "
        f"{args.warmup} untimed warm-up steps, then `learn({args.timesteps})` timed; "
        f"`predict()` median over {args.predict_calls} calls x {args.repeats} runs, one observation",
        f"- 1-min load average before the timed runs: {min(loads):.2f}-{max(loads):.2f} (about 1 = this process alone; "
        "more = other work shared the 2 cores; steps per CPU-s is less sensitive to that)",
        f"- {algo.upper()}: {ALGOS[algo][1]}, one env; policy: {ALGOS[algo][2]}, activation ReLU"
        + (", Gaussian action noise std 0.1" if algo == "td3" else ""),
        "",
        "| config | n_particles | steps/s median | steps/s min-max | PFPN/Gaussian (ratio of medians) "
        "| paired per-round ratio min-max | steps per CPU-s median | predict µs (det.) | predict µs (stoch.) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['config']} | {row['n_particles'] or '-'} | {row['median_steps_per_s']:.0f} "
            f"| {row['min_steps_per_s']:.0f}-{row['max_steps_per_s']:.0f} | {row['ratio_of_medians']:.2f} "
            f"| {row['paired_ratio_min']:.2f}-{row['paired_ratio_max']:.2f} | {row['median_steps_per_cpu_s']:.0f} "
            f"| {row['predict_det_median_us']:.0f} | {row['predict_stoch_median_us']:.0f} |"
        )
    lines += ["", "Raw timings: the JSON file of the same name.", ""]
    return "\n".join(lines)


def bench_env(env_id: str, args: argparse.Namespace) -> None:
    """Alternated runs of every config on one env; write the JSON and the markdown table."""
    configs = make_configs(args.particles)
    runs = []
    for rnd in range(args.repeats):
        for config in configs:
            run = run_once(args.algo, env_id, config, args.seed + rnd, args.timesteps, args.warmup, args.predict_calls)
            run["round"] = rnd
            runs.append(run)
            print(
                f"[{env_id}] round {rnd + 1}/{args.repeats} {config.name:>9}: {run['steps_per_s']:7.1f} steps/s "
                f"({run['steps']} steps in {run['learn_s']:.1f} s, cpu {run['learn_cpu_s']:.1f} s), "
                f"predict {run['predict_det_median_us']:.0f} µs, load {run['loadavg_1min_before']:.2f}",
                flush=True,
            )
    rows = summarize(runs, configs)
    info = machine_info()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = dict(
        vars(args), algo_kwargs=ALGOS[args.algo][1], net_kwargs=ALGOS[args.algo][2], activation_fn="ReLU", torch_num_threads=1
    )
    data = {
        "env": env_id,
        "machine": info,
        "settings": settings,
        "configs": [asdict(c) for c in configs],
        "summary": rows,
        "runs": runs,
    }
    stem = f"throughput_{args.algo}_{env_id}"
    (out / f"{stem}.json").write_text(json.dumps(data, indent=1), encoding="utf-8")
    table = markdown(args.algo, env_id, args, info, rows, [r["loadavg_1min_before"] for r in runs])
    (out / f"{stem}.md").write_text(table, encoding="utf-8")
    print(table)


def parse_args() -> argparse.Namespace:
    """Command-line flags."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=sorted(ALGOS), default="ppo", help="algorithm")
    parser.add_argument(
        "--env", nargs="+", default=["HalfCheetahBulletEnv-v0"], help="env ids, benchmarked one after the other"
    )
    parser.add_argument("--particles", nargs="+", type=int, default=[10, 35, 100], help="PFPN n_particles values")
    parser.add_argument("--repeats", type=int, default=3, help="alternated rounds (runs per config)")
    parser.add_argument("--timesteps", type=int, default=8192, help="timed learn() steps per run")
    parser.add_argument("--warmup", type=int, default=2048, help="untimed learn() steps before the timed part")
    parser.add_argument("--predict-calls", type=int, default=1000, help="predict() calls timed per run and mode")
    parser.add_argument("--seed", type=int, default=0, help="seed of round 0 (round r uses seed + r)")
    parser.add_argument("--out-dir", default="benchmarks/results", help="where the JSON and markdown go")
    return parser.parse_args()


def main() -> None:
    """Benchmark every requested env."""
    args = parse_args()
    th.set_num_threads(1)
    for env_id in args.env:
        bench_env(env_id, args)


if __name__ == "__main__":
    main()
