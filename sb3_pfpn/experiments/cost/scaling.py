"""What a PFPN policy costs against SB3's Gaussian, as a function of action dimensions and particles.

:func:`scaling_table` times PPO's ``learn()`` (the PFPN reference's Bullet settings, one env,
``torch.set_num_threads(1)``) on :class:`SyntheticEnv`, whose step costs next to nothing, so the
ratio is that of the policies alone: the worst case a user can meet (on a real simulator the env
step dilutes it). Every configuration runs in a fresh worker process (so its peak resident memory
is its own) and the configurations are alternated over rounds, so slow drifts of the machine hit
all of them alike.

Command line (``main``; ``scripts/bench_scaling.py`` runs it too): writes ``<out>/scaling_ppo.json``
(every run, machine, command) and ``<out>/scaling_ppo.md``. Example::

    python -m sb3_pfpn.experiments.cost scaling --action-dims 6 17 30 --particles 10 35 100 200 --repeats 3

Where a step's time goes: ``profile_step`` and ``profile_sac_actor`` (their command lines).
"""

from __future__ import annotations

import argparse
import functools
import json
import multiprocessing as mp
import os
import resource
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_action_dim
from torch import nn

__all__ = [
    "BREAKDOWN_DEFAULTS",
    "CostConfig",
    "SyntheticEnv",
    "main",
    "run_config",
    "sac_actor_call_times",
    "sac_step_breakdown",
    "scaling_table",
    "step_breakdown",
    "widen_gaussian_actor",
    "width_floor",
]


class SyntheticEnv(gym.Env):
    """Random observations, reward ``-|a|^2 / m``, 1000-step episodes: an env whose step is nearly free.

    :param obs_dim: observation size
    :param action_dim: action dimensions ``m`` (a Box of ``[-1, 1]^m``)
    """

    def __init__(self, obs_dim: int = 26, action_dim: int = 6) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim,), np.float32)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """A random observation ``(obs_dim,)``."""
        super().reset(seed=seed)
        self._t = 0
        return self.np_random.standard_normal(self.observation_space.shape).astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """A random observation; the episode is truncated after 1000 steps."""
        self._t += 1
        obs = self.np_random.standard_normal(self.observation_space.shape).astype(np.float32)
        return obs, -float(np.square(action).mean()), False, self._t >= 1000, {}


@dataclass(frozen=True)
class CostConfig:
    """One timed configuration.

    :param action_dim: ``m``
    :param n_particles: ``n``, or None for the Gaussian ``MlpPolicy``
    :param timesteps: timed ``learn()`` steps
    :param warmup: untimed ``learn()`` steps first
    :param seed: model seed
    :param n_steps: PPO rollout length (the reference's 2048; smaller only for smoke tests)
    """

    action_dim: int
    n_particles: int | None
    timesteps: int = 4096
    warmup: int = 2048
    seed: int = 0
    n_steps: int = 2048

    def __post_init__(self) -> None:
        for field_name in ("action_dim", "timesteps", "warmup", "n_steps"):
            value = getattr(self, field_name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{field_name} must be a positive integer, got {value!r}")
        if self.n_particles is not None and (not isinstance(self.n_particles, int) or self.n_particles < 2):
            raise ValueError(f"n_particles must be None (the Gaussian) or an integer >= 2, got {self.n_particles!r}")

    @property
    def name(self) -> str:
        """``gaussian`` or ``pfpn<n>``."""
        return "gaussian" if self.n_particles is None else f"pfpn{self.n_particles}"


def run_config(config: CostConfig) -> dict[str, Any]:
    """Time one configuration in this process (call it in a fresh process for its peak memory).

    :return: steps per second (wall and CPU), peak resident memory in MiB, parameter counts
    """
    from stable_baselines3 import PPO

    import sb3_pfpn  # noqa: F401  (the PFPN aliases)
    from sb3_pfpn.train import PPO_REFERENCE_KWARGS

    th.set_num_threads(1)
    policy_kwargs: dict[str, Any] = {"net_arch": {"pi": [256, 256], "vf": [256, 256]}, "activation_fn": th.nn.ReLU}
    if config.n_particles is not None:
        policy_kwargs["n_particles"] = config.n_particles
    model = PPO(
        "MlpPolicy" if config.n_particles is None else "PFPNMlpPolicy",
        SyntheticEnv(action_dim=config.action_dim),
        policy_kwargs=policy_kwargs,
        seed=config.seed,
        device="cpu",
        **{**PPO_REFERENCE_KWARGS, "n_steps": config.n_steps, "batch_size": min(128, config.n_steps)},
    )
    model.learn(config.warmup)
    before = model.num_timesteps
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(config.timesteps, reset_num_timesteps=False)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    steps = model.num_timesteps - before
    head = getattr(model.policy, "action_net")  # noqa: B009  (the Gaussian's Linear or the particle head)
    return {
        "m": config.action_dim,
        "config": config.name,
        "n_particles": config.n_particles,
        "seed": config.seed,
        "steps_per_s": steps / wall,
        "steps_per_cpu_s": steps / cpu,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "head_params": sum(p.numel() for p in head.parameters()),
        "loadavg_1min": os.getloadavg()[0],
    }


def scaling_table(
    action_dims: list[int], particles: list[int], repeats: int = 3, timesteps: int = 4096, warmup: int = 2048
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Alternated rounds of every (m, Gaussian or n) configuration, each in a fresh process.

    :param action_dims: the ``m`` values
    :param particles: the ``n`` values
    :param repeats: rounds (runs per configuration)
    :param timesteps: timed ``learn()`` steps per run
    :param warmup: untimed steps before
    :return: the raw runs and one summary row per (m, config): median steps/s, PFPN/Gaussian ratio of
        medians (wall and CPU time), median peak memory, head parameters
    """
    configs = [CostConfig(m, n, timesteps, warmup) for m in action_dims for n in [None, *particles]]
    runs: list[dict[str, Any]] = []
    ctx = mp.get_context("spawn")
    with ctx.Pool(1, maxtasksperchild=1) as pool:
        for rnd in range(repeats):
            for config in configs:
                run = pool.apply(run_config, (CostConfig(config.action_dim, config.n_particles, timesteps, warmup, rnd),))
                run["round"] = rnd
                runs.append(run)
                print(
                    f"round {rnd + 1}/{repeats} m={run['m']:>3} {run['config']:>9}: {run['steps_per_s']:7.1f} steps/s, "
                    f"{run['peak_rss_mib']:.0f} MiB, load {run['loadavg_1min']:.2f}",
                    flush=True,
                )
    rows = []
    for m in action_dims:
        of_m = [r for r in runs if r["m"] == m]
        base = [r for r in of_m if r["config"] == "gaussian"]
        base_wall = statistics.median(r["steps_per_s"] for r in base)
        base_cpu = statistics.median(r["steps_per_cpu_s"] for r in base)
        for name in ["gaussian", *(f"pfpn{n}" for n in particles)]:
            rs = [r for r in of_m if r["config"] == name]
            rows.append(
                {
                    "m": m,
                    "config": name,
                    "n_particles": rs[0]["n_particles"],
                    "runs": len(rs),
                    "median_steps_per_s": statistics.median(r["steps_per_s"] for r in rs),
                    "ratio_wall": statistics.median(r["steps_per_s"] for r in rs) / base_wall,
                    "ratio_cpu": statistics.median(r["steps_per_cpu_s"] for r in rs) / base_cpu,
                    "peak_rss_mib": statistics.median(r["peak_rss_mib"] for r in rs),
                    "head_params": rs[0]["head_params"],
                }
            )
    return runs, rows


def sac_actor_call_times(
    batch: int = 256, obs_dim: int = 26, action_dim: int = 6, n_particles: int = 10, rounds: int = 100
) -> dict[str, dict[str, float]]:
    """SAC's actor calls alone, Gaussian vs PFPN side by side: minimum µs per call over ``rounds``.

    One process, the caller's torch threads; every round times 5 calls of each (call, policy),
    alternated. Calls: ``grad`` (``action_log_prob`` forward and backward, SAC's actor loss),
    ``nograd`` (the critic target's draw), ``adam`` (one actor optimizer step).

    :param batch: observations per call (SAC's ``batch_size``)
    :param obs_dim: observation size (HalfCheetah: 26)
    :param action_dim: action size ``m`` (HalfCheetah: 6)
    :param n_particles: PFPN particles per dimension ``n``
    :param rounds: rounds of the minimum
    :return: ``{call: {"gaussian": µs, "pfpn<n>": µs}}``
    """
    from collections.abc import Callable

    from stable_baselines3.sac.policies import SACPolicy

    from sb3_pfpn.sac.policies import PFPNSACPolicy

    th.manual_seed(0)
    obs_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    act_space = spaces.Box(-1, 1, (action_dim,), np.float32)
    policies = {
        "gaussian": SACPolicy(obs_space, act_space, lambda _: 3e-4, net_arch=[256, 256]),
        f"pfpn{n_particles}": PFPNSACPolicy(
            obs_space, act_space, lambda _: 3e-4, net_arch=[256, 256], n_particles=n_particles
        ),
    }
    obs = th.randn(batch, obs_dim)

    def grad(p: SACPolicy) -> None:
        actions, log_prob = p.actor.action_log_prob(obs)
        (actions.sum() + log_prob.sum()).backward()

    def nograd(p: SACPolicy) -> None:
        with th.no_grad():
            p.actor.action_log_prob(obs)

    def adam(p: SACPolicy) -> None:
        p.actor.optimizer.step()

    calls: dict[str, Callable[[SACPolicy], None]] = {"grad": grad, "nograd": nograd, "adam": adam}
    best = {c: dict.fromkeys(policies, float("inf")) for c in calls}
    for _ in range(rounds):
        for c, fn in calls.items():
            for k, p in policies.items():
                start = time.perf_counter()
                for _ in range(5):
                    fn(p)
                best[c][k] = min(best[c][k], (time.perf_counter() - start) / 5 * 1e6)
    return best


class _Stopwatch:
    """Accumulates the wall time of wrapped callables under a name."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def wrap(self, name: str, fn: Any) -> Any:
        self.seconds.setdefault(name, 0.0)

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - start

        return timed


class _TimedEnv(gym.Wrapper):
    """Times ``step`` into a stopwatch (the simulator's share of a ``learn()`` step)."""

    def __init__(self, env: gym.Env, watch: _Stopwatch) -> None:
        super().__init__(env)
        self._step = watch.wrap("env_step", env.step)

    def step(self, action: Any) -> Any:
        """The wrapped env's step, timed."""
        return self._step(action)


#: Per algorithm: the timed parts, as ``(path from the model, attribute, part)``; the parts
#: inside ``train()`` (``train_rest`` is ``train`` minus them); the parts inside the collection
#: step besides the env (``collect_rest`` is the rest of it).
_BREAKDOWN_PARTS: dict[str, tuple[tuple[tuple[str, str, str], ...], tuple[str, ...], tuple[str, ...]]] = {
    "sac": (
        (
            ("", "train", "train"),
            ("policy.actor", "action_log_prob", "action_log_prob"),
            ("policy.actor.optimizer", "step", "actor_optimizer"),
            ("critic.optimizer", "step", "critic_optimizer"),
            ("replay_buffer", "sample", "buffer_sample"),
        ),
        ("action_log_prob", "actor_optimizer", "critic_optimizer", "buffer_sample"),
        (),
    ),
    "td3": (
        (
            ("", "train", "train"),
            ("actor", "forward", "actor_forward"),
            ("actor_target", "forward", "actor_target_forward"),
            ("actor.optimizer", "step", "actor_optimizer"),
            ("critic.optimizer", "step", "critic_optimizer"),
            ("replay_buffer", "sample", "buffer_sample"),
        ),
        ("actor_target_forward", "actor_optimizer", "critic_optimizer", "buffer_sample"),
        (),
    ),
    "ppo": (
        (
            ("", "train", "train"),
            ("policy", "forward", "act_forward"),
            ("policy", "evaluate_actions", "evaluate_actions"),
            ("policy.optimizer", "step", "optimizer"),
        ),
        ("evaluate_actions", "optimizer"),
        ("act_forward",),
    ),
}
#: Per algorithm: default ``(train_steps, blocks, block_steps)`` (PPO: one 2048-step rollout per block).
BREAKDOWN_DEFAULTS: dict[str, tuple[int, int, int]] = {"sac": (1500, 20, 20), "td3": (1500, 16, 25), "ppo": (2048, 8, 2048)}


def _attribute(obj: Any, path: str) -> Any:
    for name in filter(None, path.split(".")):
        obj = getattr(obj, name)
    return obj


def step_breakdown(
    algo: str = "sac",
    env_id: str = "HalfCheetahBulletEnv-v0",
    n_particles: int = 10,
    train_steps: int | None = None,
    blocks: int | None = None,
    block_steps: int | None = None,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
) -> dict[str, dict[str, float]]:
    """Where a ``learn()`` step's time goes, Gaussian vs PFPN, interleaved in one process.

    Both models get the throughput benchmark's settings for ``algo`` (:mod:`sb3_pfpn.experiments.cost.throughput`)
    and learn ``train_steps`` untimed steps; then ``blocks`` blocks of ``learn(block_steps)``
    alternate between them (order reversed every block) with timers around the env's ``step``,
    ``train()`` and the algorithm's parts:

    - SAC: the actor's ``action_log_prob`` (both calls of an update, forward only), the actor's
      and the critic's optimizer steps, the replay-buffer sampling;
    - TD3: the actor's forward (acting and the actor loss), the target actor's forward, the
      optimizer steps, the replay-buffer sampling;
    - PPO: the policy's ``forward`` (acting), ``evaluate_actions`` (the loss's forward) and the
      optimizer step.

    ``train_rest`` is ``train()`` minus the timed parts in it (backward passes, losses, Polyak
    updates; for TD3 it includes the actor loss's forward); ``collect_rest`` is the step minus
    ``train()``, the env and (PPO) the acting forward (buffer writes, callbacks, SB3's own work;
    for TD3 the acting forward too, which ``actor_forward`` counts with the actor loss's). The
    timers cost a few µs per call.

    :param algo: ``"sac"``, ``"td3"`` or ``"ppo"``
    :param env_id: gymnasium id (Bullet ids register themselves)
    :param n_particles: PFPN particles per dimension
    :param train_steps: untimed steps first (the states the timings are taken in); None:
        :data:`BREAKDOWN_DEFAULTS`
    :param blocks: timed blocks per model; None: the default
    :param block_steps: ``learn()`` steps per block; None: the default
    :param seed: both models' seed
    :param overrides: algorithm arguments that replace the benchmark's (e.g. a short PPO ``n_steps``)
    :return: ``{"gaussian" | "pfpn<n>": {part: µs per step}}``, ``total`` included
    """
    from sb3_pfpn.experiments.cost.throughput import SAC_KWARGS, build_model, make_configs

    if algo not in _BREAKDOWN_PARTS:
        raise ValueError(f"algo must be one of {sorted(_BREAKDOWN_PARTS)}, got {algo!r}")
    defaults = BREAKDOWN_DEFAULTS[algo]
    train_steps = defaults[0] if train_steps is None else train_steps
    blocks = defaults[1] if blocks is None else blocks
    block_steps = defaults[2] if block_steps is None else block_steps
    for name, value in (("train_steps", train_steps), ("blocks", blocks), ("block_steps", block_steps)):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    timed, in_train, in_collect = _BREAKDOWN_PARTS[algo]
    starts = {} if algo == "ppo" else {"learning_starts": min(SAC_KWARGS["learning_starts"], train_steps - 1)}
    overrides = {**starts, **(overrides or {})}
    models: dict[str, tuple[Any, _Stopwatch]] = {}
    for config in make_configs([n_particles]):
        watch = _Stopwatch()
        wrap = functools.partial(_TimedEnv, watch=watch)
        model, _ = build_model(algo, env_id, config, seed, wrap=wrap, overrides=overrides)
        model.learn(train_steps)
        for path, attr, part in timed:
            obj = _attribute(model, path)
            setattr(obj, attr, watch.wrap(part, getattr(obj, attr)))  # on the instance: the class stays
        watch.seconds = dict.fromkeys(watch.seconds, 0.0)  # the untimed steps do not count
        watch.seconds["total"] = 0.0
        models[config.name] = (model, watch)
    names = list(models)
    for block in range(blocks):
        for name in names if block % 2 == 0 else names[::-1]:
            model, watch = models[name]
            start = time.perf_counter()
            model.learn(block_steps, reset_num_timesteps=False)
            watch.seconds["total"] += time.perf_counter() - start
    steps = blocks * block_steps
    out: dict[str, dict[str, float]] = {}
    for name, (_, watch) in models.items():
        us = {part: seconds / steps * 1e6 for part, seconds in watch.seconds.items()}
        us["train_rest"] = us["train"] - sum(us[p] for p in in_train)
        us["collect_rest"] = us["total"] - us["train"] - us["env_step"] - sum(us[p] for p in in_collect)
        out[name] = us
    return out


def sac_step_breakdown(
    env_id: str = "HalfCheetahBulletEnv-v0",
    n_particles: int = 10,
    train_steps: int = 1500,
    blocks: int = 20,
    block_steps: int = 20,
    seed: int = 0,
) -> dict[str, dict[str, float]]:
    """:func:`step_breakdown` for SAC (the parts and arguments are described there).

    :return: ``{"gaussian" | "pfpn<n>": {part: µs per step}}``, ``total`` included
    """
    return step_breakdown("sac", env_id, n_particles, train_steps, blocks, block_steps, seed)


class _SlicedLinear(nn.Linear):
    """A ``Linear`` layer with ``out_features`` outputs of which only the first ``keep`` are returned.

    The whole layer is computed, backpropagated (zeros for the dropped outputs), stepped by the
    optimizer and Polyak-averaged: it costs what a layer of that width costs.
    """

    def __init__(self, in_features: int, out_features: int, keep: int) -> None:
        super().__init__(in_features, out_features)
        self.keep = keep

    def forward(self, x: th.Tensor) -> th.Tensor:
        """``(B, in_features)`` -> ``(B, keep)``."""
        return super().forward(x)[:, : self.keep]


def widen_gaussian_actor(model: Any, width: int) -> None:
    """Give an SB3 SAC or TD3 model's Gaussian actor output layers of ``width`` outputs in all (in place).

    SAC's ``mu`` and ``log_std`` layers get ``width // 2`` and ``width - width // 2`` outputs, TD3's last
    layer (before ``tanh``) ``width``; each returns only its first ``m`` outputs, so the policy acts and
    learns as a Gaussian one with freshly initialised output layers, at the cost of a PFPN logits layer
    of ``width = m * n`` outputs. The actor's optimizer is rebuilt over the new parameters (same class
    and arguments); TD3's target actor gets the same layers and the actor's weights.

    :param model: an SB3 ``SAC`` or ``TD3`` with SB3's ``MlpPolicy``
    :param width: outputs in all, at least twice the action dimensions
    """
    from stable_baselines3 import SAC, TD3

    actor = model.actor
    m = get_action_dim(model.action_space)
    if width < 2 * m:
        raise ValueError(f"width must be at least 2 * action dimensions = {2 * m}, got {width}")
    mu = getattr(actor, "mu", None)  # a PFPN actor has none
    if isinstance(model, SAC) and isinstance(mu, nn.Linear):
        actor.mu = _SlicedLinear(mu.in_features, width // 2, m)
        actor.log_std = _SlicedLinear(mu.in_features, width - width // 2, m)
    elif isinstance(model, TD3) and isinstance(mu, nn.Sequential) and isinstance(mu[-2], nn.Linear):
        latent = mu[-2].in_features
        for a in (actor, model.actor_target):
            a.mu[-2] = _SlicedLinear(latent, width, m)
        model.actor_target.load_state_dict(actor.state_dict())
    else:
        raise ValueError(
            f"widen_gaussian_actor needs an SB3 SAC or TD3 model with the Gaussian MlpPolicy, got {type(model).__name__} "
            f"with {type(model.policy).__name__}"
        )
    old = actor.optimizer
    actor.optimizer = type(old)(actor.parameters(), **old.defaults)  # the layers were replaced in place


def width_floor(
    algo: str = "sac",
    env_id: str = "HalfCheetahBulletEnv-v0",
    n_particles: int = 10,
    train_steps: int = 1500,
    rounds: int = 10,
    gradient_steps: int = 60,
    seed: int = 0,
) -> dict[str, float]:
    """How much of PFPN's extra ``train()`` cost is the logits layer's size alone (SAC, TD3).

    A PFPN actor ends in one layer of ``m * n`` logits where SB3's Gaussian actor ends in layers of
    ``2 m`` (SAC) or ``m`` (TD3) outputs. Three models with the throughput benchmark's settings
    (:mod:`sb3_pfpn.experiments.cost.throughput`) learn ``train_steps`` steps: the Gaussian, the same Gaussian with output
    layers ``m * n`` wide (:func:`widen_gaussian_actor`), and PFPN. Then ``rounds`` rounds each time
    ``model.train(gradient_steps)`` for every model, alternated (the order reversed every round),
    from their replay buffers. ``widened - gaussian`` is what the layer's width costs any policy with
    state-dependent weights over ``m * n`` particles; ``pfpn - widened`` is the rest, the mixture's
    own work (its draw, density and straight-through passes and the extra particle parameters).

    :param algo: ``"sac"`` or ``"td3"``
    :param env_id: gymnasium id (Bullet ids register themselves)
    :param n_particles: PFPN particles per dimension ``n``
    :param train_steps: untimed ``learn()`` steps first (fills the buffers; the states timed in)
    :param rounds: timed rounds
    :param gradient_steps: gradient steps per timed ``train()`` call
    :param seed: the models' seed
    :return: median µs per gradient step of ``gaussian``, ``widened`` and ``pfpn<n>``, and the
        differences ``width`` (widened - gaussian) and ``mixture`` (pfpn - widened)
    """
    from sb3_pfpn.experiments.cost.throughput import SAC_KWARGS, build_model, make_configs

    if algo not in ("sac", "td3"):
        raise ValueError(f"algo must be 'sac' or 'td3' (off-policy actors with a logits layer), got {algo!r}")
    for name, value in (("train_steps", train_steps), ("rounds", rounds), ("gradient_steps", gradient_steps)):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    gaussian, pfpn = make_configs([n_particles])
    overrides = {"learning_starts": min(SAC_KWARGS["learning_starts"], train_steps - 1)}
    models: dict[str, Any] = {}
    for name, config in (("gaussian", gaussian), ("widened", gaussian), (pfpn.name, pfpn)):
        model, _ = build_model(algo, env_id, config, seed, overrides=overrides)
        if name == "widened":
            widen_gaussian_actor(model, get_action_dim(model.action_space) * n_particles)
        model.learn(train_steps)
        models[name] = model
    names = list(models)
    times: dict[str, list[float]] = {name: [] for name in names}
    batch_size = SAC_KWARGS["batch_size"]
    for i in range(rounds):
        for name in names if i % 2 == 0 else names[::-1]:
            start = time.perf_counter()
            models[name].train(gradient_steps=gradient_steps, batch_size=batch_size)
            times[name].append((time.perf_counter() - start) / gradient_steps * 1e6)
    out = {name: statistics.median(t) for name, t in times.items()}
    out["width"] = out["widened"] - out["gaussian"]
    out["mixture"] = out[pfpn.name] - out["widened"]
    return out


def main(argv: list[str] | None = None) -> None:
    """Parse the flags, run the table, write JSON and markdown."""
    from sb3_pfpn.benchmark.records import command_line
    from sb3_pfpn.benchmark.run import machine_info

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--action-dims", nargs="+", type=int, default=[6, 17, 30])
    parser.add_argument("--particles", nargs="+", type=int, default=[10, 35, 100, 200])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--timesteps", type=int, default=4096)
    parser.add_argument("--warmup", type=int, default=2048)
    parser.add_argument("--out-dir", default="benchmarks/results/cost")
    args = parser.parse_args(argv)
    runs, rows = scaling_table(args.action_dims, args.particles, args.repeats, args.timesteps, args.warmup)
    info = machine_info()
    info["command"] = command_line()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling_ppo.json").write_text(
        json.dumps({"machine": info, "settings": vars(args), "summary": rows, "runs": runs}, indent=1)
    )
    loads = [r["loadavg_1min"] for r in runs]
    lines = [
        "# PPO cost scaling: PFPN vs Gaussian by action dimensions m and particles n",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores; torch.set_num_threads(1)",
        f"- protocol: {args.repeats} alternated rounds, each run a fresh process: {args.warmup} untimed steps, then "
        f"`learn({args.timesteps})` timed; PPO with the reference's Bullet settings, [256, 256] ReLU, one synthetic env "
        "(random observations, step nearly free: the ratio is the policies' alone, a worst case)",
        f"- 1-min load average after the runs: {min(loads):.2f}-{max(loads):.2f} (about 1 = this process alone)",
        "",
        "| m | config | m x n | steps/s median | PFPN/Gaussian (wall) | PFPN/Gaussian (CPU time) "
        "| head parameters | peak RSS MiB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        mn = "-" if r["n_particles"] is None else str(r["m"] * r["n_particles"])
        lines.append(
            f"| {r['m']} | {r['config']} | {mn} | {r['median_steps_per_s']:.0f} | {r['ratio_wall']:.2f} "
            f"| {r['ratio_cpu']:.2f} | {r['head_params']} | {r['peak_rss_mib']:.0f} |"
        )
    (out / "scaling_ppo.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
