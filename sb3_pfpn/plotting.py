"""Pictures of a PFPN policy: its particles before vs after training, and its TensorBoard scalars.

Two entry points (thin scripts: ``scripts/plot_particles.py``, ``scripts/plot_tensorboard.py``):

- :func:`plot_particles_from_model` loads a saved PFPN model, rolls its policy out in the
  environment (with the saved ``VecNormalize`` observation statistics when given), and plots, per
  action dimension, every particle's position and std in action units together with its **mean
  weight** over the visited states, for the trained policy and for a freshly built one (same
  class, spaces and ``policy_kwargs``, seeded) scored on the same states. The numbers go to a
  JSON file next to the PNG.
- :func:`plot_tensorboard_scalars` reads SB3's TensorBoard event files with TensorBoard's own
  ``EventAccumulator`` (no TensorFlow) and plots ``rollout/ep_rew_mean`` and the
  :class:`~sb3_pfpn.common.callbacks.PFPNLoggerCallback` scalars against timesteps.

Particle positions in action units: the on-policy policies (PPO, A2C, TRPO) use the raw
particle means (SB3 clips the sampled action to the Box); the off-policy actors (SAC, TQC,
CrossQ, TD3, DDPG) squash each particle with ``tanh`` into ``[-1, 1]``, which SB3 rescales
linearly to the Box, so a position is ``low + (tanh(mu) + 1) / 2 * (high - low)`` and its std
interval is the image of ``[mu - sigma, mu + sigma]`` under the same map (asymmetric).

matplotlib (and tensorboard) are imported inside the functions: ``pip install sb3-pfpn[extra]``.
The figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, so no
pyplot state or interactive backend is touched.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from sb3_pfpn.common.checks import check_saved_model
from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import ParticleHead

__all__ = [
    "DEFAULT_SCALAR_TAGS",
    "ParticleReport",
    "ParticleSnapshot",
    "actor_particle_head",
    "collect_states",
    "fresh_policy",
    "load_model",
    "make_eval_env",
    "mean_weights",
    "particle_report",
    "plot_particle_report",
    "plot_particles_from_model",
    "plot_tensorboard_scalars",
    "read_tensorboard_scalars",
    "snapshot",
    "to_action_units",
]

#: The scalars :func:`plot_tensorboard_scalars` plots by default (those present in the logs).
DEFAULT_SCALAR_TAGS = ("rollout/ep_rew_mean", "train/dead_particles", "train/resampled_total", "train/weight_entropy")

_EXTRA_HINT = "pip install sb3-pfpn[extra]"


# ----- lazy optional imports ---------------------------------------------------------------
def _figure(**kwargs: Any) -> Any:
    """A bare matplotlib ``Figure`` on the Agg canvas (no pyplot, no global backend switch).

    :param kwargs: ``Figure`` arguments (``figsize``, ``layout``, ...)
    :return: the figure
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"The sb3_pfpn plots need matplotlib: {_EXTRA_HINT}") from exc
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _event_accumulator(path: str) -> Any:
    """TensorBoard's ``EventAccumulator`` for one run folder, every scalar kept.

    :param path: folder holding ``events.out.tfevents.*`` files
    :return: the loaded accumulator
    """
    try:
        from tensorboard.backend.event_processing.event_accumulator import SCALARS, EventAccumulator
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"Reading TensorBoard logs needs tensorboard: {_EXTRA_HINT}") from exc
    acc = EventAccumulator(path, size_guidance={SCALARS: 0})
    acc.Reload()
    return acc


# ----- where the particles are ------------------------------------------------------------
def actor_particle_head(policy: BasePolicy) -> tuple[ParticleHead, bool]:
    """The particle head that acts, and whether its particles are squashed with ``tanh``.

    On-policy PFPN policies keep it in ``policy.action_net``; off-policy ones in
    ``policy.actor.head`` (TD3/DDPG also have ``actor_target.head``, which is not the acting one).

    :param policy: an SB3 policy
    :return: ``(head, squashed)``
    :raises ValueError: when the policy has no particle head (e.g. a Gaussian policy)
    """
    actor_head = getattr(getattr(policy, "actor", None), "head", None)
    if isinstance(actor_head, ParticleHead):
        return actor_head, True
    action_net = getattr(policy, "action_net", None)
    if isinstance(action_net, ParticleHead):
        return action_net, False
    raise ValueError(
        f"{type(policy).__name__} has no particle head (sb3_pfpn ParticleHead): it is not a PFPN policy, so there are "
        "no particles to plot. Plot a model trained with a PFPN policy, e.g. PPO('PFPNMlpPolicy', env)."
    )


def _box_bounds(policy: BasePolicy) -> tuple[np.ndarray, np.ndarray]:
    space = policy.action_space
    if not isinstance(space, spaces.Box):
        raise ValueError(f"PFPN policies act on a Box action space, this policy has {space!r}")
    return space.low.astype(np.float64).ravel(), space.high.astype(np.float64).ravel()


@dataclass
class ParticleSnapshot:
    """One policy's particles, in parameter space and in action units, and their mean weights.

    All arrays are ``(m, n)`` for ``m`` action dimensions and ``n`` particles.

    :param loc: particle means as stored in the head (pre-tanh for squashed actors)
    :param std: particle stds as stored in the head (pre-tanh for squashed actors)
    :param position: particle positions in action units
    :param position_low: action-unit image of ``loc - std``
    :param position_high: action-unit image of ``loc + std``
    :param mean_weight: weight of each particle averaged over the evaluated states (rows sum to 1)
    """

    loc: np.ndarray
    std: np.ndarray
    position: np.ndarray
    position_low: np.ndarray
    position_high: np.ndarray
    mean_weight: np.ndarray

    def to_dict(self) -> dict[str, list[list[float]]]:
        """JSON-able nested lists, one inner list (``n`` values) per action dimension."""
        return {name: np.asarray(value, dtype=np.float64).tolist() for name, value in vars(self).items()}


def to_action_units(x: np.ndarray, low: np.ndarray, high: np.ndarray, squashed: bool) -> np.ndarray:
    """Map particle-space values to action units.

    :param x: values in the head's parameter space, ``(m, n)``
    :param low: Box lower bounds, ``(m,)``
    :param high: Box upper bounds, ``(m,)``
    :param squashed: whether the actor squashes (``low + (tanh(x) + 1) / 2 * (high - low)``);
        otherwise ``x`` is returned unchanged
    :return: action-unit values, ``(m, n)``
    """
    if not squashed:
        return np.asarray(x, dtype=np.float64)
    return low[:, None] + 0.5 * (np.tanh(x) + 1.0) * (high - low)[:, None]


@th.no_grad()
def _mixture(policy: BasePolicy, obs: np.ndarray | dict[str, np.ndarray]) -> ParticleMixture:
    """The acting mixture for a batch of observations (no statistics fed, no resampling).

    :param policy: a PFPN policy in evaluation mode
    :param obs: a batch of (already normalised) observations, ``(B, *obs_shape)``
    :return: the mixture, batch ``(B,)``, event ``(m,)``
    """
    obs_tensor, _ = policy.obs_to_tensor(obs)
    _, squashed = actor_particle_head(policy)
    if squashed:
        return policy.actor.get_mixture(obs_tensor)  # type: ignore[union-attr, operator]
    return policy.get_distribution(obs_tensor).distribution  # type: ignore[operator]


def mean_weights(policy: BasePolicy, states: np.ndarray | dict[str, np.ndarray], batch_size: int = 1024) -> np.ndarray:
    """Weight of each particle averaged over a set of states.

    :param policy: a PFPN policy
    :param states: observations as the policy sees them (normalised), ``(N, *obs_shape)``
    :param batch_size: states per forward pass
    :return: mean weights, ``(m, n)``; each row sums to 1
    """
    head, _ = actor_particle_head(policy)
    policy.set_training_mode(False)
    n_states = len(next(iter(states.values()))) if isinstance(states, dict) else len(states)
    if n_states == 0:
        raise ValueError("mean_weights needs at least one state")
    total = th.zeros(head.action_dim, head.n_particles, dtype=th.float64)
    for start in range(0, n_states, batch_size):
        if isinstance(states, dict):
            batch: np.ndarray | dict[str, np.ndarray] = {k: v[start : start + batch_size] for k, v in states.items()}
        else:
            batch = states[start : start + batch_size]
        total += _mixture(policy, batch).weights.sum(dim=0).double().cpu()
    return (total / n_states).numpy()


def snapshot(policy: BasePolicy, states: np.ndarray | dict[str, np.ndarray]) -> ParticleSnapshot:
    """A policy's particles in parameter space and action units, with their mean weights over ``states``.

    :param policy: a PFPN policy
    :param states: observations as the policy sees them, ``(N, *obs_shape)``
    :return: the snapshot, arrays ``(m, n)``
    """
    head, squashed = actor_particle_head(policy)
    low, high = _box_bounds(policy)
    loc = head.loc.detach().cpu().double().numpy()
    std = head.std.detach().cpu().double().numpy()
    return ParticleSnapshot(
        loc=loc,
        std=std,
        position=to_action_units(loc, low, high, squashed),
        position_low=to_action_units(loc - std, low, high, squashed),
        position_high=to_action_units(loc + std, low, high, squashed),
        mean_weight=mean_weights(policy, states),
    )


# ----- models, envs, rollouts -----------------------------------------------------------
def _algorithms() -> dict[str, type[BaseAlgorithm]]:
    """Algorithm name -> class; sb3-contrib's when it imports (RecurrentPPO is not supported here)."""
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    table: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "a2c": A2C, "sac": SAC, "td3": TD3, "ddpg": DDPG}
    try:
        from sb3_contrib import TQC, TRPO, CrossQ
    except ImportError:
        return table
    table.update(tqc=TQC, trpo=TRPO, crossq=CrossQ)
    return table


def load_model(path: str | Path, algo: str) -> BaseAlgorithm:
    """Load a saved model on the CPU.

    :param path: the ``.zip`` written by ``model.save``
    :param algo: ``ppo``, ``a2c``, ``sac``, ``td3``, ``ddpg`` (and ``tqc``, ``trpo``, ``crossq``
        with sb3-contrib), case-insensitive
    :return: the model
    """
    table = _algorithms()
    key = algo.lower()
    if key not in table:
        raise ValueError(f"Unknown algo {algo!r}; choose one of {sorted(table)}")
    check_saved_model(path, table[key])
    return table[key].load(str(path), device="cpu")


def make_eval_env(env_id: str, seed: int = 0, vecnormalize: str | Path | None = None) -> VecEnv:
    """One environment, wrapped in frozen ``VecNormalize`` observation statistics when given.

    :param env_id: gymnasium id (``*BulletEnv-v0`` ids are registered on demand)
    :param seed: environment seed
    :param vecnormalize: path of ``VecNormalize.save`` output, or None
    :return: a one-env ``VecEnv`` whose observations are what the policy saw in training
    """
    if env_id not in gym.registry and "Bullet" in env_id:
        import pybullet_envs_gymnasium  # noqa: F401  (registers the *BulletEnv-v0 ids)
    if env_id not in gym.registry:
        raise ValueError(f"Unknown environment id {env_id!r}")
    venv: VecEnv = DummyVecEnv([lambda: gym.make(env_id)])
    venv.seed(seed)
    if vecnormalize is not None:
        venv = VecNormalize.load(str(vecnormalize), venv)
        venv.training, venv.norm_reward = False, False  # frozen statistics
    return venv


def _env_action(policy: BasePolicy, action: np.ndarray, squashed: bool) -> np.ndarray:
    """What SB3's ``predict`` hands the env: the squashed action rescaled to the Box, or the raw one clipped."""
    low, high = _box_bounds(policy)
    if squashed:
        return low + 0.5 * (action + 1.0) * (high - low)
    return np.clip(action, low, high)


def collect_states(
    policy: BasePolicy, env: VecEnv, n_steps: int, deterministic: bool = True, seed: int = 0
) -> np.ndarray | dict[str, np.ndarray]:
    """Roll a PFPN policy out and record the observations it acted on.

    The actions come straight from the acting mixture (its mode, or a draw), not from
    ``model.predict``, so the rollout feeds no weight statistics and never resamples.

    :param policy: the PFPN policy that acts
    :param env: a ``VecEnv`` (one or more envs; observations already normalised as in training)
    :param n_steps: number of env steps (each records ``env.num_envs`` states)
    :param deterministic: act with the highest-weight particle, else draw from the mixture
    :param seed: torch seed for the draws
    :return: observations, ``(n_steps * num_envs, *obs_shape)`` (a dict of such arrays for dict spaces)
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    head, squashed = actor_particle_head(policy)
    policy.set_training_mode(False)
    obs = env.reset()
    seen: list[Any] = []
    with th.random.fork_rng(devices=[]), th.no_grad():
        th.manual_seed(seed)
        for _ in range(n_steps):
            seen.append(obs)
            mixture = _mixture(policy, obs)  # type: ignore[arg-type]  # VecEnv observations are never tuples here
            action = (mixture.deterministic(head.deterministic_action) if deterministic else mixture.sample()).cpu().numpy()
            obs, _, _, _ = env.step(_env_action(policy, action, squashed))
    if isinstance(seen[0], dict):
        return {k: np.concatenate([o[k] for o in seen]) for k in seen[0]}
    return np.concatenate(seen)


def fresh_policy(model: BaseAlgorithm, seed: int = 0) -> BasePolicy:
    """A policy as the model's was before training: same class, spaces and ``policy_kwargs``, seeded.

    :param model: a (loaded) PFPN model
    :param seed: torch seed of the initialisation (the global RNG is left as it was)
    :return: the new policy, in evaluation mode, on the model's device
    """
    with th.random.fork_rng(devices=[]):
        th.manual_seed(seed)
        policy = model.policy_class(model.observation_space, model.action_space, model.lr_schedule, **model.policy_kwargs)
    policy = policy.to(model.device)
    policy.set_training_mode(False)
    return policy


# ----- the report and its figure -----------------------------------------------------------
@dataclass
class ParticleReport:
    """Particles of a freshly built and of a trained policy, scored on the same states.

    :param algo: algorithm name
    :param env_id: environment id
    :param policy_class: the policy class name
    :param squashed: whether the actor squashes its particles with tanh
    :param n_particles: particles per dimension ``n``
    :param action_low: Box lower bounds, ``(m,)``
    :param action_high: Box upper bounds, ``(m,)``
    :param n_states: number of evaluated states
    :param deterministic: whether the rollout acted with the highest-weight particle
    :param seed: seed of the rollout and of the fresh policy
    :param before: the fresh policy's snapshot
    :param after: the trained policy's snapshot
    :param dead_particles: particles dead now by the trained head's running statistics, per dimension ``(m,)``
    :param resampled_total: particles the trained head has resampled over its life
    :param states: the evaluated observations (not written to JSON)
    """

    algo: str
    env_id: str
    policy_class: str
    squashed: bool
    n_particles: int
    action_low: list[float]
    action_high: list[float]
    n_states: int
    deterministic: bool
    seed: int
    before: ParticleSnapshot
    after: ParticleSnapshot
    dead_particles: list[int]
    resampled_total: int
    states: Any = field(default=None, repr=False)

    @property
    def action_dim(self) -> int:
        """Action dimensions ``m``."""
        return len(self.action_low)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (everything but the states)."""
        data = {k: v for k, v in vars(self).items() if k not in ("states", "before", "after")}
        data.update(action_dim=self.action_dim, before=self.before.to_dict(), after=self.after.to_dict())
        return data


def particle_report(
    model: BaseAlgorithm,
    env: VecEnv,
    env_id: str,
    algo: str,
    n_steps: int = 2000,
    deterministic: bool = True,
    seed: int = 0,
) -> ParticleReport:
    """Roll the trained policy out, then score its particles and a fresh policy's on those states.

    :param model: a (loaded) PFPN model
    :param env: the env to roll out in (normalised as in training), see :func:`make_eval_env`
    :param env_id: environment id (for the record)
    :param algo: algorithm name (for the record)
    :param n_steps: rollout length in env steps
    :param deterministic: act with the highest-weight particle, else draw
    :param seed: seed of the draws and of the fresh policy
    :return: the report
    """
    trained = model.policy
    head, squashed = actor_particle_head(trained)
    low, high = _box_bounds(trained)
    states = collect_states(trained, env, n_steps, deterministic=deterministic, seed=seed)
    n_states = len(next(iter(states.values()))) if isinstance(states, dict) else len(states)
    return ParticleReport(
        algo=algo.lower(),
        env_id=env_id,
        policy_class=type(trained).__name__,
        squashed=squashed,
        n_particles=head.n_particles,
        action_low=low.tolist(),
        action_high=high.tolist(),
        n_states=n_states,
        deterministic=deterministic,
        seed=seed,
        before=snapshot(fresh_policy(model, seed), states),
        after=snapshot(trained, states),
        dead_particles=head.dead_mask().sum(dim=1).tolist(),
        resampled_total=int(head.n_resampled),
        states=states,
    )


def _grid(count: int) -> tuple[int, int]:
    """Rows and columns for ``count`` subplots, at most 5 columns (17 dims: 4 x 5)."""
    cols = min(count, 5, max(1, math.ceil(math.sqrt(count))))
    return math.ceil(count / cols), cols


def plot_particle_report(report: ParticleReport, out: str | Path, dpi: int = 120) -> Path:
    """Draw a report: one subplot per action dimension, before (grey) vs after (colour).

    Each particle is a marker at (position, mean weight) with a horizontal bar over its
    ±1 std interval in action units; the dashed lines are the Box bounds, the dotted line
    the uniform weight ``1 / n``.

    :param report: what :func:`particle_report` returned
    :param out: PNG path (parent folders are created)
    :param dpi: resolution
    :return: the PNG path
    """
    rows, cols = _grid(report.action_dim)
    fig = _figure(figsize=(max(3.4 * cols, 6.0), 2.7 * rows + 0.9), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharey=True)
    styles = (
        ("before", report.before, dict(color="0.55", mfc="white", marker="o", label="before training (fresh policy)")),
        ("after", report.after, dict(color="C3", mfc="C3", marker="o", label="after training")),
    )
    for i in range(rows * cols):
        ax = axes[i // cols][i % cols]
        if i >= report.action_dim:
            ax.set_visible(False)
            continue
        for _, snap, style in styles:
            x = snap.position[i]
            xerr = np.stack([x - snap.position_low[i], snap.position_high[i] - x])
            ax.errorbar(x, snap.mean_weight[i], xerr=xerr, linestyle="none", markersize=5, capsize=2, elinewidth=1, **style)
        ax.axvline(report.action_low[i], color="k", linestyle="--", linewidth=0.7)
        ax.axvline(report.action_high[i], color="k", linestyle="--", linewidth=0.7)
        ax.axhline(1.0 / report.n_particles, color="k", linestyle=":", linewidth=0.7)
        ax.set_title(f"action dim {i}", fontsize=9)
        if i % cols == 0:
            ax.set_ylabel("mean weight")
        if i // cols == rows - 1 or i + cols >= report.action_dim:
            ax.set_xlabel("action" + (" (tanh-squashed particles)" if report.squashed else ""), fontsize=8)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    policy_mode = "deterministic" if report.deterministic else "stochastic"
    fig.suptitle(
        f"{report.algo.upper()} + PFPN on {report.env_id}, {report.n_particles} particles per dimension (bars: ±1 std)\n"
        f"mean weight over {report.n_states} states visited by the trained {policy_mode} policy",
        fontsize=9,
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def plot_particles_from_model(
    model_path: str | Path,
    algo: str,
    env_id: str,
    out: str | Path = "particles.png",
    vecnormalize: str | Path | None = None,
    n_steps: int = 2000,
    deterministic: bool = True,
    seed: int = 0,
    json_path: str | Path | None = None,
) -> ParticleReport:
    """Load a saved PFPN model, plot its particles before vs after training, dump the numbers.

    :param model_path: the saved ``.zip``
    :param algo: algorithm name (``ppo``, ``a2c``, ``sac``, ``td3``, ``ddpg``, ...)
    :param env_id: the environment the model was trained on
    :param out: PNG path
    :param vecnormalize: the ``VecNormalize`` statistics saved with the model (None: raw observations)
    :param n_steps: rollout length in env steps
    :param deterministic: roll out with the highest-weight particle, else draw
    :param seed: seed of the env, the draws and the fresh policy
    :param json_path: where the numbers go (default: ``out`` with a ``.json`` suffix)
    :return: the report
    :raises ValueError: when the model's policy has no particles
    """
    model = load_model(model_path, algo)
    actor_particle_head(model.policy)  # fail before building an env when the model is not PFPN
    env = make_eval_env(env_id, seed=seed, vecnormalize=vecnormalize)
    try:
        report = particle_report(model, env, env_id, algo, n_steps=n_steps, deterministic=deterministic, seed=seed)
    finally:
        env.close()
    png = plot_particle_report(report, out)
    json_out = Path(json_path) if json_path is not None else png.with_suffix(".json")
    data = report.to_dict()
    data.update(model=str(model_path), vecnormalize=None if vecnormalize is None else str(vecnormalize))
    json_out.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return report


# ----- TensorBoard ------------------------------------------------------------------------
def _run_dirs(logdir: Path) -> list[Path]:
    """Folders under ``logdir`` (itself included) that hold event files, sorted."""
    if not logdir.exists():
        raise FileNotFoundError(f"No TensorBoard log folder at {logdir}")
    return sorted({p.parent for p in logdir.rglob("events.out.tfevents.*")})


def read_tensorboard_scalars(
    logdir: str | Path, tags: Sequence[str] = DEFAULT_SCALAR_TAGS
) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Scalars from every run folder under ``logdir``.

    :param logdir: a TensorBoard log folder (SB3's ``tensorboard_log``, or one run inside it)
    :param tags: scalar tags to read; missing ones are skipped
    :return: ``{tag: {run: (steps, values)}}``, run names relative to ``logdir``, arrays ``(T,)``;
        only tags found in at least one run
    :raises ValueError: when no event files or none of the tags are found
    """
    logdir = Path(logdir)
    runs = _run_dirs(logdir)
    if not runs:
        raise ValueError(f"No TensorBoard event files (events.out.tfevents.*) under {logdir}")
    found: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    available: set[str] = set()
    for run in runs:
        acc = _event_accumulator(str(run))
        present = set(acc.Tags().get("scalars", []))
        available |= present
        name = str(run.relative_to(logdir)) if run != logdir else run.name
        for tag in tags:
            if tag in present:
                events = acc.Scalars(tag)
                steps = np.array([e.step for e in events], dtype=np.int64)
                values = np.array([e.value for e in events], dtype=np.float64)
                found.setdefault(tag, {})[name] = (steps, values)
    if not found:
        raise ValueError(f"None of the tags {list(tags)} are in the logs under {logdir}; found: {sorted(available)}")
    return found


def plot_tensorboard_scalars(
    logdir: str | Path, tags: Sequence[str] = DEFAULT_SCALAR_TAGS, out: str | Path = "scalars.png", dpi: int = 120
) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Plot TensorBoard scalars against timesteps, one subplot per tag found, one line per run.

    :param logdir: a TensorBoard log folder
    :param tags: scalar tags (those present are plotted, in this order)
    :param out: PNG path (parent folders are created)
    :param dpi: resolution
    :return: what was plotted, ``{tag: {run: (steps, values)}}``
    """
    data = read_tensorboard_scalars(logdir, tags)
    present = [t for t in tags if t in data]
    rows, cols = _grid(len(present)) if len(present) > 2 else (1, len(present))
    fig = _figure(figsize=(4.2 * cols, 2.8 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True)
    for i in range(rows * cols):
        ax = axes[i // cols][i % cols]
        if i >= len(present):
            ax.set_visible(False)
            continue
        tag = present[i]
        for run, (steps, values) in sorted(data[tag].items()):
            ax.plot(steps, values, marker=".", markersize=3, linewidth=1, label=run)
        ax.set_title(tag, fontsize=9)
        ax.ticklabel_format(axis="y", useOffset=False)
        if i + cols >= len(present):  # the lowest visible subplot of each column
            ax.set_xlabel("timesteps")
        ax.grid(alpha=0.3)
        if len(data[tag]) > 1:
            ax.legend(fontsize=7)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return data
