"""``learn()`` throughput and ``predict()`` latency: SB3's Gaussian ``MlpPolicy`` vs ``PFPNMlpPolicy``.

The cost tier (docs/guide/benchmark.md, 'The tiers'); ``python -m sb3_pfpn.experiments.cost throughput`` is the
command line (``main``; ``scripts/bench_throughput.py`` runs it too). Every config runs
the same hyperparameters (the PFPN reference's Bullet settings, :data:`ALGOS`) in one process
with ``torch.set_num_threads(1)``, alternated over rounds: round ``r`` runs every config once
(Gaussian, PFPN n=10, 35, ...) on a fresh model with seed ``seed + r``, so slow drifts of the
machine hit every config alike. A model first learns ``warmup`` steps untimed (allocations, the
first backward), then ``learn(timesteps, reset_num_timesteps=False)`` is timed.

Two protocols:

- whole runs (``block_steps=None``): each config's timed steps run in one ``learn()`` call, one
  config after the other. A run of ~20 s can fall into a slow or a fast phase of a shared machine,
  so per-round ratios scatter (0.73-1.11 for SAC on HalfCheetah on 2026-12-16).
- interleaved blocks (``block_steps=k``): all configs of a round are built and warmed up, then
  their timed steps alternate in ``learn(k)`` blocks, the order reversed every block (ABBA), so
  every config sees the same phases of the machine; a config's time is the sum of its blocks.
  On-policy algorithms collect whole rollouts, so a block is at least one rollout.

After the timed steps ``predict()`` of one observation is timed ``predict_calls`` times
(deterministic and stochastic).

One run's ratio moves by several points with the phase of a shared machine. :func:`pool_runs`
pools the paired per-round ratios of several runs of the same protocol (``pool``)
and gives their median with a bootstrap interval that resamples whole runs, so a verdict against
a target rests on every run taken, not on the one that happened to land in a quiet phase.

Command line: ``--algo`` picks PPO, SAC or TD3; round ``r`` runs every config (Gaussian, PFPN n=10,
35, 100, ...) once with seed ``--seed + r``; ``--block-steps K`` interleaves the configs of a round
in ``learn(K)`` blocks. Results: ``<out>/throughput_<algo>_<env>.json`` (every raw timing, machine,
versions, command) and ``<out>/throughput_<algo>_<env>.md`` (table).

Examples::

    python -m sb3_pfpn.experiments.cost throughput --env HalfCheetahBulletEnv-v0 HumanoidBulletEnv-v0 --particles 10 35 100
    python -m sb3_pfpn.experiments.cost throughput --algo sac --particles 10 --timesteps 1500 --warmup 400
    python -m sb3_pfpn.experiments.cost throughput --algo sac --particles 10 --timesteps 3000 --warmup 400 --block-steps 100
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise

from sb3_pfpn.train import PPO_REFERENCE_KWARGS

__all__ = [
    "ALGOS",
    "BenchSettings",
    "Config",
    "bench_env",
    "build_model",
    "main",
    "make_configs",
    "make_env",
    "markdown",
    "pool_runs",
    "pooled_markdown",
    "run_once",
    "run_round_interleaved",
    "summarize",
]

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
#: TD3 settings: as SAC's, plus Gaussian action noise of std 0.1 (added in :func:`build_model`).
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


@dataclass(frozen=True)
class BenchSettings:
    """What one benchmark measures.

    :param algo: ``"ppo"``, ``"sac"`` or ``"td3"``
    :param particles: PFPN ``n_particles`` values, one config each (after the Gaussian)
    :param repeats: alternated rounds (runs per config)
    :param timesteps: timed ``learn()`` steps per run
    :param warmup: untimed ``learn()`` steps before the timed part
    :param predict_calls: ``predict()`` calls timed per run and mode
    :param seed: seed of round 0 (round ``r`` uses ``seed + r``)
    :param block_steps: interleave the configs of a round in blocks of this many steps; None runs
        each config's timed steps in one call
    :param flush_denormal: ``torch.set_flush_denormal(True)`` for the whole benchmark (x86: subnormal
        floats count as zero); the default leaves torch's setting (off)
    """

    algo: str = "ppo"
    particles: tuple[int, ...] = (10, 35, 100)
    repeats: int = 3
    timesteps: int = 8192
    warmup: int = 2048
    predict_calls: int = 1000
    seed: int = 0
    block_steps: int | None = None
    flush_denormal: bool = False

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {self.algo!r}")
        for name in ("repeats", "timesteps", "predict_calls"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.warmup < 0:
            raise ValueError(f"warmup must be >= 0, got {self.warmup}")
        if self.block_steps is not None and not 1 <= self.block_steps <= self.timesteps:
            raise ValueError(f"block_steps must be in [1, timesteps={self.timesteps}] or None, got {self.block_steps}")
        if not self.particles or any(n < 2 for n in self.particles):
            raise ValueError(f"particles must list counts >= 2, got {self.particles!r}")


def make_configs(particles: tuple[int, ...] | list[int]) -> list[Config]:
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


def make_env(env_id: str) -> gym.Env:
    """``gym.make(env_id)``, registering the PyBullet envs first for a Bullet id."""
    if "Bullet" in env_id:
        import pybullet_envs_gymnasium  # noqa: F401  (registers the Bullet envs)
    return gym.make(env_id)


def build_model(
    algo: str,
    env_id: str,
    config: Config,
    seed: int,
    wrap: Callable[[gym.Env], gym.Env] | None = None,
    overrides: dict[str, Any] | None = None,
) -> tuple[BaseAlgorithm, gym.Env]:
    """A fresh model of ``config`` on a new ``env_id`` env, with the benchmark's settings (:data:`ALGOS`).

    :param algo: a key of :data:`ALGOS`
    :param env_id: gymnasium id
    :param config: the policy
    :param seed: the model's seed
    :param wrap: applied to the env before the model gets it (e.g. a timing wrapper)
    :param overrides: algorithm arguments that replace the benchmark's (e.g. ``learning_starts``)
    :return: the model and its env
    """
    env = make_env(env_id) if wrap is None else wrap(make_env(env_id))
    algo_class, algo_kwargs, net_kwargs = ALGOS[algo]
    algo_kwargs = {**algo_kwargs, **(overrides or {})}
    policy_kwargs = dict(net_kwargs, activation_fn=th.nn.ReLU, **config.policy_kwargs)
    extra: dict[str, Any] = {}
    if algo == "td3":
        m = env.action_space.shape[0]  # type: ignore[index]
        extra["action_noise"] = NormalActionNoise(np.zeros(m), 0.1 * np.ones(m))
    model = algo_class(
        config.policy, env, policy_kwargs=policy_kwargs, seed=seed, verbose=0, device="cpu", **algo_kwargs, **extra
    )
    return model, env


def _record(
    config: Config, seed: int, warmup_steps: int, warmup_s: float, steps: int, wall: float, cpu: float, load: float
) -> dict[str, Any]:
    return {
        "config": config.name,
        "seed": seed,
        "warmup_steps": warmup_steps,
        "warmup_s": warmup_s,
        "steps": steps,
        "learn_s": wall,
        "learn_cpu_s": cpu,
        "steps_per_s": steps / wall,
        "steps_per_cpu_s": steps / cpu,
        # 1-min load average before the timed part (this run itself counts ~1): flags runs that shared the CPUs.
        "loadavg_1min_before": load,
    }


def _add_latencies(run: dict[str, Any], model: BaseAlgorithm, env: gym.Env, seed: int, calls: int) -> None:
    obs, _ = env.reset(seed=seed)
    det = predict_latency_us(model, obs, calls, deterministic=True)
    sto = predict_latency_us(model, obs, calls, deterministic=False)
    run.update(
        predict_det_median_us=statistics.median(det),
        predict_stoch_median_us=statistics.median(sto),
        predict_det_us=[round(t, 2) for t in det],
        predict_stoch_us=[round(t, 2) for t in sto],
    )


def run_once(settings: BenchSettings, env_id: str, config: Config, seed: int) -> dict[str, Any]:
    """One fresh model: untimed warm-up, timed ``learn(timesteps)`` in one call, then ``predict()`` latencies.

    :return: the raw timings of the run
    """
    model, env = build_model(settings.algo, env_id, config, seed)
    start = time.perf_counter()
    model.learn(settings.warmup)
    warmup_s = time.perf_counter() - start
    steps_before = model.num_timesteps
    load = os.getloadavg()[0]
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(settings.timesteps, reset_num_timesteps=False)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    run = _record(config, seed, steps_before, warmup_s, model.num_timesteps - steps_before, wall, cpu, load)
    _add_latencies(run, model, env, seed, settings.predict_calls)
    env.close()
    return run


def run_round_interleaved(settings: BenchSettings, env_id: str, configs: list[Config], seed: int) -> list[dict[str, Any]]:
    """One round with the configs' timed steps interleaved in ``learn(block_steps)`` blocks (ABBA order).

    :return: one raw-timings record per config (its time is the sum of its blocks; ``blocks`` counts them)
    """
    if settings.block_steps is None:
        raise ValueError("run_round_interleaved needs settings.block_steps")
    built = []
    for config in configs:
        model, env = build_model(settings.algo, env_id, config, seed)
        start = time.perf_counter()
        model.learn(settings.warmup)
        built.append((config, model, env, time.perf_counter() - start, model.num_timesteps))
    load = os.getloadavg()[0]
    wall = [0.0] * len(built)
    cpu = [0.0] * len(built)
    done, blocks = 0, 0
    while done < settings.timesteps:
        block = min(settings.block_steps, settings.timesteps - done)
        order = range(len(built)) if blocks % 2 == 0 else range(len(built) - 1, -1, -1)
        for i in order:
            model = built[i][1]
            w, c = time.perf_counter(), time.process_time()
            model.learn(block, reset_num_timesteps=False)
            wall[i] += time.perf_counter() - w
            cpu[i] += time.process_time() - c
        done += block
        blocks += 1
    runs = []
    for i, (config, model, env, warmup_s, steps_before) in enumerate(built):
        run = _record(config, seed, steps_before, warmup_s, model.num_timesteps - steps_before, wall[i], cpu[i], load)
        run["blocks"] = blocks
        _add_latencies(run, model, env, seed, settings.predict_calls)
        env.close()
        runs.append(run)
    return runs


def summarize(runs: list[dict[str, Any]], configs: list[Config]) -> list[dict[str, Any]]:
    """Per config: median and min-max steps/s, ratio of medians to Gaussian, paired per-round ratios, latencies.

    :param runs: raw records with ``config``, ``round``, ``steps_per_s``, ``steps_per_cpu_s`` and the latencies
    :param configs: the configs, the Gaussian (the ratios' base) named ``gaussian``
    :return: one row per config, in ``configs`` order
    """
    by_config = {c.name: sorted((r for r in runs if r["config"] == c.name), key=lambda r: r["round"]) for c in configs}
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
                "paired_ratio_median": statistics.median(paired),
                "paired_ratio_min": min(paired),
                "paired_ratio_max": max(paired),
                "predict_det_median_us": statistics.median(t for r in rs for t in r["predict_det_us"]),
                "predict_stoch_median_us": statistics.median(t for r in rs for t in r["predict_stoch_us"]),
            }
        )
    return rows


def markdown(
    settings: BenchSettings, env_id: str, info: dict[str, Any], rows: list[dict[str, Any]], loads: list[float]
) -> str:
    """The results table with the command, machine, versions and settings above it."""
    s = settings
    if s.block_steps is None:
        protocol = (
            f"{s.repeats} alternated rounds over the configs; each run a fresh model (seed {s.seed}+round), "
            f"{s.warmup} untimed warm-up steps, then `learn({s.timesteps})` timed"
        )
    else:
        protocol = (
            f"{s.repeats} rounds; in each, one fresh model per config (seed {s.seed}+round), {s.warmup} untimed "
            f"warm-up steps each, then {s.timesteps} timed steps each, interleaved in `learn({s.block_steps})` "
            "blocks, the config order reversed every block"
        )
    lines = [
        f"# {s.algo.upper()} throughput on {env_id}: Gaussian `MlpPolicy` vs `PFPNMlpPolicy`",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}",
        f"- machine: {info['cpu_model']}, {info['cpu_count']} cores, {info['platform']}; torch.set_num_threads(1)",
        f"- versions: python {info['python']}, torch {info['torch']}, stable-baselines3 {info['stable_baselines3']}, "
        f"gymnasium {info['gymnasium']}, sb3_pfpn {info['sb3_pfpn']}",
        f"- protocol: {protocol}; `predict()` median over {s.predict_calls} calls x {s.repeats} runs, one observation"
        + ("; `torch.set_flush_denormal(True)` (subnormal floats flushed to zero)" if s.flush_denormal else ""),
        f"- 1-min load average before the timed runs: {min(loads):.2f}-{max(loads):.2f} (about 1 = this process alone; "
        "more = other work shared the 2 cores; steps per CPU-s is less sensitive to that)",
        f"- {s.algo.upper()}: {ALGOS[s.algo][1]}, one env; policy: {ALGOS[s.algo][2]}, activation ReLU"
        + (", Gaussian action noise std 0.1" if s.algo == "td3" else ""),
        "",
        "| config | n_particles | steps/s median | steps/s min-max | PFPN/Gaussian (ratio of medians) "
        "| paired per-round ratio median (min-max) | steps per CPU-s median | predict µs (det.) | predict µs (stoch.) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['config']} | {row['n_particles'] or '-'} | {row['median_steps_per_s']:.0f} "
            f"| {row['min_steps_per_s']:.0f}-{row['max_steps_per_s']:.0f} | {row['ratio_of_medians']:.2f} "
            f"| {row['paired_ratio_median']:.2f} ({row['paired_ratio_min']:.2f}-{row['paired_ratio_max']:.2f}) "
            f"| {row['median_steps_per_cpu_s']:.0f} "
            f"| {row['predict_det_median_us']:.0f} | {row['predict_stoch_median_us']:.0f} |"
        )
    exact = ", ".join(
        f"{row['config']} {row['ratio_of_medians']:.4f} (paired {row['paired_ratio_median']:.4f})"
        for row in rows
        if row["config"] != "gaussian"
    )
    # the columns round to two decimals, so a 0.9296 prints as 0.93: compare targets with these
    lines += ["", f"PFPN/Gaussian ratio of medians to four decimals: {exact}.", ""]
    lines += ["Raw timings: the JSON file of the same name.", ""]
    return "\n".join(lines)


def bench_env(env_id: str, settings: BenchSettings, out_dir: str | Path, verbose: bool = True) -> dict[str, Any]:
    """Alternated runs of every config on one env; write ``throughput_<algo>_<env>.json`` and ``.md``.

    :param env_id: gymnasium id (Bullet ids register themselves)
    :param settings: what to measure
    :param out_dir: where the two files go (created)
    :param verbose: print a line per run
    :return: the JSON document (``summary`` has the rows of :func:`summarize`)
    """
    if not settings.flush_denormal:
        return _bench_env(env_id, settings, out_dir, verbose)
    if not th.set_flush_denormal(True):
        raise RuntimeError(
            "flush_denormal=True: this CPU does not support flushing subnormal floats (torch.set_flush_denormal)"
        )
    try:
        return _bench_env(env_id, settings, out_dir, verbose)
    finally:
        th.set_flush_denormal(False)  # torch's default


def _bench_env(env_id: str, settings: BenchSettings, out_dir: str | Path, verbose: bool) -> dict[str, Any]:
    from sb3_pfpn.benchmark.run import machine_info

    configs = make_configs(settings.particles)
    runs: list[dict[str, Any]] = []
    for rnd in range(settings.repeats):
        seed = settings.seed + rnd
        if settings.block_steps is None:
            batch = [run_once(settings, env_id, config, seed) for config in configs]
        else:
            batch = run_round_interleaved(settings, env_id, configs, seed)
        for run in batch:
            run["round"] = rnd
            runs.append(run)
            if verbose:
                print(
                    f"[{env_id}] round {rnd + 1}/{settings.repeats} {run['config']:>9}: {run['steps_per_s']:7.1f} steps/s "
                    f"({run['steps']} steps in {run['learn_s']:.1f} s, cpu {run['learn_cpu_s']:.1f} s), "
                    f"predict {run['predict_det_median_us']:.0f} µs, load {run['loadavg_1min_before']:.2f}",
                    flush=True,
                )
    rows = summarize(runs, configs)
    info = machine_info()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    algo_kwargs, net_kwargs = ALGOS[settings.algo][1], ALGOS[settings.algo][2]
    data = {
        "env": env_id,
        "machine": info,
        "settings": dict(
            asdict(settings), algo_kwargs=algo_kwargs, net_kwargs=net_kwargs, activation_fn="ReLU", torch_num_threads=1
        ),
        "configs": [asdict(c) for c in configs],
        "summary": rows,
        "runs": runs,
    }
    stem = f"throughput_{settings.algo}_{env_id.replace('/', '_')}"
    (out / f"{stem}.json").write_text(json.dumps(data, indent=1), encoding="utf-8")
    table = markdown(settings, env_id, info, rows, [r["loadavg_1min_before"] for r in runs])
    (out / f"{stem}.md").write_text(table, encoding="utf-8")
    if verbose:
        print(table)
    return data


# ----- pooling several runs of one protocol ------------------------------------------------------

#: Top-level keys of a :func:`bench_env` document that pooling reads.
DOCUMENT_KEYS: tuple[str, ...] = ("env", "machine", "settings", "configs", "summary", "runs")
#: Settings that must agree for runs to be pooled (``repeats`` and ``seed`` may differ).
POOL_KEYS: tuple[str, ...] = ("algo", "timesteps", "warmup", "block_steps", "flush_denormal", "algo_kwargs", "net_kwargs")


def _paired_ratios(doc: dict[str, Any], config: str, label: str) -> list[float]:
    """``config`` / Gaussian steps/s per round of one benchmark document, in round order."""
    by_round: dict[int, dict[str, float]] = {}
    for run in doc["runs"]:
        by_round.setdefault(int(run["round"]), {})[run["config"]] = float(run["steps_per_s"])
    ratios = []
    for rnd in sorted(by_round):
        pair = by_round[rnd]
        if "gaussian" not in pair or config not in pair:
            raise ValueError(
                f"{label}: round {rnd} lacks a 'gaussian' or {config!r} run (it has {sorted(pair)}); "
                "pool only complete benchmark files written by bench_throughput"
            )
        ratios.append(pair[config] / pair["gaussian"])
    return ratios


def pool_runs(
    documents: list[tuple[str, dict[str, Any]]],
    config: str = "pfpn10",
    target: float | None = None,
    n_boot: int = 10_000,
    seed: int = 0,
) -> dict[str, Any]:
    """Pool the paired per-round ratios of several benchmark runs of one protocol.

    Every round of every run gives one paired ratio (``config``'s steps/s over the Gaussian's in
    the same round). The pooled median is the median of all of them; its 95% interval is a
    percentile bootstrap that draws whole runs with replacement (runs differ more from each other
    than rounds within a run do, so drawing rounds would give too narrow an interval).

    :param documents: ``(label, document)`` pairs, each a JSON document of :func:`bench_env`
    :param config: the PFPN config to compare with the Gaussian (``pfpn10``, ...)
    :param target: a ratio to judge against (``None``: no verdict)
    :param n_boot: bootstrap resamples
    :param seed: seed of the bootstrap's generator
    :return: ``runs`` (label, date, rounds, ratio of medians, paired median per run), ``rounds``,
        ``pooled_median``, ``ci95`` (low, high), ``runs_at_target`` and ``verdict`` (``met``: the
        interval's low end at or above ``target``; ``not met``: its high end below; else ``undecided``)
    :raises ValueError: no documents, a document that is not a benchmark's, one from another
        protocol, env or config set, or bad ``n_boot``
    """
    if not documents:
        raise ValueError("pool_runs needs at least one benchmark document")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    runs, per_run = [], []
    first_label, first = documents[0]
    for label, doc in documents:
        missing = [key for key in DOCUMENT_KEYS if not isinstance(doc, dict) or key not in doc]
        if missing:
            raise ValueError(f"{label}: not a bench_throughput JSON document (no {', '.join(missing)})")
        for key in POOL_KEYS:
            if doc["settings"].get(key) != first["settings"].get(key):
                raise ValueError(
                    f"{label}: setting {key!r} is {doc['settings'].get(key)!r}, but {first_label} has "
                    f"{first['settings'].get(key)!r}; pool only runs of one protocol"
                )
        if doc["env"] != first["env"]:
            raise ValueError(f"{label}: env {doc['env']!r}, but {first_label} has {first['env']!r}")
        names = {c["name"] for c in doc["configs"]}
        if config not in names:
            raise ValueError(f"{label}: no config {config!r} (it has {sorted(names)}); pass --config")
        ratios = _paired_ratios(doc, config, label)
        row = next((r for r in doc["summary"] if r["config"] == config), None)
        if row is None:
            raise ValueError(f"{label}: its summary has no row for {config!r}; rewrite it with bench_throughput")
        per_run.append(ratios)
        runs.append(
            {
                "label": label,
                "date": doc["machine"].get("date", "?"),
                "rounds": len(ratios),
                "ratio_of_medians": float(row["ratio_of_medians"]),
                "paired_median": statistics.median(ratios),
            }
        )
    pooled = [r for ratios in per_run for r in ratios]
    rng = np.random.default_rng(seed)
    medians = np.empty(n_boot)
    for b in range(n_boot):
        drawn = rng.integers(0, len(per_run), size=len(per_run))
        medians[b] = np.median(np.concatenate([per_run[i] for i in drawn]))
    low, high = (float(v) for v in np.percentile(medians, [2.5, 97.5]))
    result: dict[str, Any] = {
        "algo": first["settings"]["algo"],
        "env": first["env"],
        "config": config,
        "runs": runs,
        "rounds": len(pooled),
        "pooled_median": statistics.median(pooled),
        "ci95": (low, high),
        "n_boot": n_boot,
        "target": target,
        "runs_at_target": None,
        "verdict": None,
    }
    if target is not None:
        result["runs_at_target"] = sum(r["ratio_of_medians"] >= target for r in runs)
        result["verdict"] = "met" if low >= target else "not met" if high < target else "undecided"
    return result


def pooled_markdown(pooled: dict[str, Any], command: str | None = None) -> str:
    """A table of the pooled runs (one row each) and the pooled line under it.

    :param pooled: what :func:`pool_runs` returned
    :param command: the command line that pooled them, printed above the table
    """
    lines = [
        f"# {pooled['algo'].upper()} on {pooled['env']}: {pooled['config']} / Gaussian over {len(pooled['runs'])} runs",
        "",
        *([f"- command: `{command}`", ""] if command else []),
        "| run | date (UTC) | rounds | ratio of medians | paired median |",
        "|---|---|---|---|---|",
    ]
    for run in pooled["runs"]:
        ratios = f"{run['ratio_of_medians']:.4f} | {run['paired_median']:.4f}"
        lines.append(f"| {run['label']} | {run['date']} | {run['rounds']} | {ratios} |")
    low, high = pooled["ci95"]
    line = (
        f"Pooled paired ratio over {pooled['rounds']} rounds: median {pooled['pooled_median']:.4f}, "
        f"95% interval {low:.4f}-{high:.4f} (bootstrap over runs, {pooled['n_boot']} resamples)"
    )
    if pooled["target"] is not None:
        line += (
            f"; target {pooled['target']:.2f}: {pooled['verdict']} "
            f"({pooled['runs_at_target']} of {len(pooled['runs'])} runs at it by the ratio of medians)"
        )
    return "\n".join([*lines, "", line + ".", ""])


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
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
    parser.add_argument(
        "--block-steps", type=int, default=None, help="interleave the configs of a round in learn() blocks of this many steps"
    )
    parser.add_argument(
        "--flush-denormal", action="store_true", help="torch.set_flush_denormal(True) for the benchmark (x86 CPUs)"
    )
    parser.add_argument("--out-dir", default="benchmarks/results/cost", help="where the JSON and markdown go")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Benchmark every requested env."""
    args = parse_args(argv)
    settings = BenchSettings(
        algo=args.algo,
        particles=tuple(args.particles),
        repeats=args.repeats,
        timesteps=args.timesteps,
        warmup=args.warmup,
        predict_calls=args.predict_calls,
        seed=args.seed,
        block_steps=args.block_steps,
        flush_denormal=args.flush_denormal,
    )
    th.set_num_threads(1)
    for env_id in args.env:
        bench_env(env_id, settings, args.out_dir)


if __name__ == "__main__":
    main()
