"""Running benchmark jobs: one in this process (:func:`run_job`), or a grid (:func:`run_jobs`).

A finished job is one JSON line of the results file, appended under an exclusive file lock (so
parallel writers, and machines sharing a file system, can append to the same file). A job whose
:attr:`~sb3_pfpn.benchmark.grid.Job.key` is already in the file is skipped, so runs from
different sittings add up. :mod:`~sb3_pfpn.benchmark.engines` runs a grid on local processes or
on a Ray cluster.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import A2C, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization
from torch import nn

from sb3_pfpn.benchmark.checkpoint import Checkpoint, CheckpointCallback, restore_rng
from sb3_pfpn.benchmark.engines import run_grid
from sb3_pfpn.benchmark.grid import ENV_WRAPPED_FAMILIES, Job
from sb3_pfpn.benchmark.records import append_record, load_records, machine_info
from sb3_pfpn.common.checks import check_saved_model

__all__ = [
    "TRAIN_STAT_KEYS",
    "PeriodicEval",
    "TrainStats",
    "append_record",
    "auc",
    "check_env_id",
    "load_records",
    "machine_info",
    "run_job",
    "run_jobs",
]

ALGO_CLASSES: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "a2c": A2C, "sac": SAC}
_ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh}


class PeriodicEval(BaseCallback):
    """Evaluation on a separate env at step 0, every ``eval_freq`` steps and at the end.

    Each point evaluates the deterministic policy; with ``stochastic=True`` also the stochastic
    one (``mean_return_stochastic``, ``std_return_stochastic``), on the same eval env right after.
    The eval env's ``VecNormalize`` statistics (if any) are copied from the training env first.

    :param eval_env: the evaluation env (``VecNormalize(training=False, norm_reward=False)`` when normalised)
    :param eval_freq: env steps (all training envs together) between evaluations
    :param n_episodes: episodes per evaluation
    :param stochastic: also evaluate the stochastic policy at every point
    """

    def __init__(self, eval_env: VecEnv, eval_freq: int, n_episodes: int, stochastic: bool = False) -> None:
        super().__init__()
        self.eval_env, self.eval_freq, self.n_episodes = eval_env, eval_freq, n_episodes
        self.stochastic = stochastic
        self.next_eval = 0
        self.curve: list[dict[str, float]] = []

    def _returns(self, deterministic: bool) -> list[float]:
        returns, _ = evaluate_policy(
            self.model, self.eval_env, self.n_episodes, deterministic=deterministic, return_episode_rewards=True
        )
        return list(map(float, returns))  # type: ignore[arg-type]

    def evaluate(self) -> None:
        """Record one evaluation: mean and std of the episode returns at the current step."""
        sync_envs_normalization(self.training_env, self.eval_env)
        returns = self._returns(deterministic=True)
        point = {"timesteps": self.num_timesteps, "mean_return": float(np.mean(returns)), "std_return": float(np.std(returns))}
        self.logger.record("eval/mean_reward", point["mean_return"])
        if self.stochastic:
            returns = self._returns(deterministic=False)
            point["mean_return_stochastic"] = float(np.mean(returns))
            point["std_return_stochastic"] = float(np.std(returns))
            self.logger.record("eval/mean_reward_stochastic", point["mean_return_stochastic"])
        self.curve.append(point)
        self.next_eval += self.eval_freq

    def _on_training_start(self) -> None:
        if not self.curve:  # a resumed run keeps its curve
            self.evaluate()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.curve[-1]["timesteps"] != self.num_timesteps:
            self.evaluate()


#: SB3 logger keys kept per update by :class:`TrainStats` (those an algorithm does not log are absent;
#: the per-dimension ``train/weight_entropy_d<i>`` of a PFPN head are kept too).
TRAIN_STAT_KEYS: tuple[str, ...] = (
    "train/approx_kl",
    "train/clip_fraction",
    "train/entropy_loss",
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/explained_variance",
    "train/std",
    "train/weight_entropy",
    "train/top_weight_share",
    "train/action_spread",
    "train/dead_particles",
    "train/resampled_total",
)


class TrainStats(BaseCallback):
    """Keep the logger's per-update training statistics (approx_kl, clip fraction, entropy, ...).

    An on-policy algorithm records its ``train/*`` values in ``train()`` and dumps them at the
    next iteration's log; this callback reads them at the start of the next rollout, before that
    dump, so each entry is one update: ``{"timesteps": t, "approx_kl": ..., ...}``. The rollout
    statistics of :class:`~sb3_pfpn.common.callbacks.PFPNLoggerCallback` (``weight_entropy``:
    how sharp the weights are; ``dead_particles``, ``resampled_total``) are those of the rollout
    the update trained on, read at its end (place this callback after that one). PFPN policies
    also get ``std_median``, the particles' median std after the update, and
    ``loc_displacement`` / ``loc_displacement_max``: the mean and largest ``|mu - mu_0|`` of the
    particle means from where they were when training started (:attr:`initial_loc`).
    """

    def __init__(self) -> None:
        super().__init__()
        self.updates: list[dict[str, float]] = []
        self._rollout: dict[str, float] = {}
        #: the particle means ``(m, n)`` at the start of training (kept by a resumed run's checkpoint)
        self.initial_loc: list[list[float]] | None = None

    def _read(self) -> dict[str, float]:
        values = self.logger.name_to_value
        kept = [k for k in values if k in TRAIN_STAT_KEYS or k.startswith("train/weight_entropy_d")]
        return {k.split("/", 1)[1]: float(values[k]) for k in kept}

    def _on_training_start(self) -> None:
        head = _particle_head(self.model)
        if head is not None and self.initial_loc is None:
            self.initial_loc = head.loc.detach().cpu().tolist()

    def _on_rollout_end(self) -> None:
        self._rollout = self._read()

    def _on_rollout_start(self) -> None:
        entry = {**self._rollout, **self._read()}
        if "approx_kl" not in entry and "value_loss" not in entry and "actor_loss" not in entry:
            return  # no update has run since the last rollout
        head = _particle_head(self.model)
        if head is not None:
            entry["std_median"] = float(head.std.detach().median())
            if self.initial_loc is not None:
                moved = (head.loc.detach().cpu() - th.tensor(self.initial_loc)).abs()
                entry["loc_displacement"], entry["loc_displacement_max"] = float(moved.mean()), float(moved.max())
        self.updates.append({"timesteps": float(self.num_timesteps), **entry})

    def _on_step(self) -> bool:
        return True


def auc(curve: list[dict[str, float]], field: str = "mean_return") -> float:
    """Time-averaged mean eval return: the trapezoidal area under the curve divided by its timestep span.

    :param curve: eval points ``{"timesteps": t, field: r, ...}``
    :param field: the return to average (``mean_return_stochastic`` for the stochastic evaluation)
    """
    x = np.array([p["timesteps"] for p in curve], dtype=float)
    y = np.array([p[field] for p in curve], dtype=float)
    if len(x) < 2 or x[-1] == x[0]:
        return float(y[-1])
    return float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)) / (x[-1] - x[0]))


def check_env_id(env_id: str) -> None:
    """Import the env's package (``sb3_pfpn``; ``pybullet_envs_gymnasium`` for Bullet ids) and check it is registered.

    :param env_id: gymnasium env id
    :raises ValueError: when the id is not registered
    """
    import sb3_pfpn  # noqa: F401  (aliases and the papers' envs)

    if "Bullet" in env_id:
        import pybullet_envs_gymnasium  # noqa: F401
    if env_id not in gym.registry:
        raise ValueError(f"env id {env_id!r} is not registered (is its package installed and imported?)")


def _make_envs(job: Job, step: int = 0) -> tuple[VecEnv, VecEnv]:
    """The job's training and evaluation envs, seeded ``seed + step`` and ``seed + 10_000 + step``."""
    check_env_id(job.env_id)
    settings = job.settings()
    wrap: dict[str, Any] = {}
    if job.family in ENV_WRAPPED_FAMILIES:  # SB3's MultiCategorical over DISCRETE's bins
        from sb3_pfpn.envs.binned import BinnedActions

        wrap = {"wrapper_class": BinnedActions, "wrapper_kwargs": {"n_bins": job.n_bins}}
    env = make_vec_env(job.env_id, n_envs=settings["n_envs"], seed=job.seed + step, **wrap)
    eval_env = make_vec_env(job.env_id, n_envs=1, seed=job.seed + 10_000 + step, **wrap)
    if settings["normalize"] is not None:
        env = VecNormalize(env, **settings["normalize"])
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    return env, eval_env


def build_model(job: Job, tensorboard_log: str | None = None, device: str = "cpu") -> tuple[BaseAlgorithm, VecEnv]:
    """The job's model on its training env, and its evaluation env.

    :param job: the job
    :param tensorboard_log: TensorBoard folder, or None
    :param device: torch device of the model (``cpu``, ``cuda``, ``auto``)
    :return: ``(model, eval_env)``
    """
    settings = job.settings()
    env, eval_env = _make_envs(job)
    policy_kwargs = dict(settings["policy_kwargs"])
    policy_kwargs["activation_fn"] = _ACTIVATIONS[policy_kwargs["activation_fn"]]
    model = ALGO_CLASSES[job.algo](
        job.policy,
        env,
        policy_kwargs=policy_kwargs,
        seed=job.seed,
        device=device,
        verbose=0,
        tensorboard_log=tensorboard_log,
        **settings["hyperparams"],
    )
    return model, eval_env


def _resume_model(
    job: Job, checkpoint: Checkpoint, step: int, tensorboard_log: str | None, device: str
) -> tuple[BaseAlgorithm, VecEnv]:
    """The model of a checkpoint on rebuilt envs (reseeded from its step), and the eval env."""
    env, eval_env = _make_envs(job, step)
    folder = checkpoint.current
    if isinstance(env, VecNormalize):
        env = VecNormalize.load(str(folder / "vecnormalize.pkl"), env.venv)
    check_saved_model(folder / "model.zip", ALGO_CLASSES[job.algo])  # a damaged checkpoint is named, not unpickled
    model = ALGO_CLASSES[job.algo].load(folder / "model.zip", env=env, device=device, tensorboard_log=tensorboard_log)
    if (folder / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
        model.load_replay_buffer(folder / "replay_buffer.pkl")
    return model, eval_env


def run_job(
    job: Job,
    save_dir: str | None = None,
    tensorboard_log: str | None = None,
    threads: int = 1,
    device: str = "cpu",
    checkpoint_dir: str | Path | None = None,
    checkpoint_freq: int = 100_000,
) -> dict[str, Any]:
    """Train one job with periodic evaluation and return its record.

    :param job: the job
    :param save_dir: if given, the final model (and ``VecNormalize`` statistics) are saved under
        it, in ``<save_dir>/<key with / as _>/`` with the job's fields in ``job.json``
    :param tensorboard_log: if given, TensorBoard logs (with the PFPN scalars) go under it
    :param threads: ``torch.set_num_threads`` for the job (the CPUs it was given)
    :param device: torch device of the model
    :param checkpoint_dir: if given, the job is resumable: a checkpoint
        (:mod:`~sb3_pfpn.benchmark.checkpoint`) is written to ``<checkpoint_dir>/<key with / as _>/``
        every ``checkpoint_freq`` env steps, and a job that finds one there continues from it
    :param checkpoint_freq: env steps between checkpoints
    :return: the record: the job, its settings, the eval curve, final return, AUC, wall time
        (all sittings together), the steps a sitting resumed from (``resumed_from``), machine
    """
    from sb3_pfpn.common.callbacks import PFPNLoggerCallback

    th.set_num_threads(threads)
    checkpoint = None if checkpoint_dir is None else Checkpoint(Path(checkpoint_dir) / job.key.replace("/", "_"), job.key)
    state: dict[str, Any] = checkpoint.state() if checkpoint is not None and checkpoint.exists() else {}
    if state:
        assert checkpoint is not None
        model, eval_env = _resume_model(job, checkpoint, state["num_timesteps"], tensorboard_log, device)
        restore_rng(checkpoint.rng())  # after the load, which reseeds from the model's seed
    else:
        model, eval_env = build_model(job, tensorboard_log, device)
    evaluation = PeriodicEval(eval_env, job.eval_freq, job.eval_episodes, stochastic=job.eval_stochastic)
    stats = TrainStats()
    evaluation.curve, evaluation.next_eval = state.get("curve", []), state.get("next_eval", 0)
    stats.updates, stats.initial_loc = state.get("train_stats", []), state.get("initial_loc")
    spent, resumed_from = float(state.get("wall_s", 0.0)), [*state.get("resumed_from", [])]
    if state:
        resumed_from.append(int(state["num_timesteps"]))
    callbacks: list[BaseCallback] = [evaluation]
    if job.family == "pfpn":
        callbacks.append(PFPNLoggerCallback())
    callbacks.append(stats)  # after the PFPN logger: it reads what that one records at a rollout's end
    start = time.perf_counter()
    if checkpoint is not None:

        def snapshot() -> dict[str, Any]:
            return {
                "curve": evaluation.curve,
                "next_eval": evaluation.next_eval,
                "train_stats": stats.updates,
                "initial_loc": stats.initial_loc,
                "wall_s": spent + time.perf_counter() - start,
                "resumed_from": resumed_from,
            }

        next_save = (model.num_timesteps // checkpoint_freq + 1) * checkpoint_freq
        callbacks.append(CheckpointCallback(checkpoint, checkpoint_freq, snapshot, next_save=next_save))
    model.learn(
        job.timesteps - model.num_timesteps,
        callback=CallbackList(callbacks),
        tb_log_name=job.key.replace("/", "_"),
        reset_num_timesteps=not state,
    )
    wall_s = spent + time.perf_counter() - start
    env = model.get_env()
    assert env is not None  # the model was built on its training env
    if save_dir is not None:
        target = Path(save_dir) / job.key.replace("/", "_")
        target.mkdir(parents=True, exist_ok=True)
        model.save(target / "model.zip")
        saved = {**job.to_dict(), "settings": job.settings()}  # the settings as run (defaults change)
        (target / "job.json").write_text(json.dumps(saved, sort_keys=True), encoding="utf-8")
        if isinstance(env, VecNormalize):
            env.save(str(target / "vecnormalize.pkl"))
    env.close()
    eval_env.close()
    return {
        "key": job.key,
        "job": job.to_dict(),
        "label": job.label,
        "settings": job.settings(),
        "curve": evaluation.curve,
        "final_return": evaluation.curve[-1]["mean_return"],
        "auc": auc(evaluation.curve),
        **(
            {
                "final_return_stochastic": evaluation.curve[-1]["mean_return_stochastic"],
                "auc_stochastic": auc(evaluation.curve, "mean_return_stochastic"),
            }
            if job.eval_stochastic
            else {}
        ),
        "train_stats": stats.updates,
        "wall_s": wall_s,
        **({"resumed_from": resumed_from} if resumed_from else {}),
        "steps_per_s": job.timesteps / wall_s,
        "machine": machine_info(),
        **_particle_record(model),
    }


def _particle_head(model: BaseAlgorithm) -> Any:
    """The PFPN particle head of a model's policy (on-policy ``action_net``, off-policy ``actor.head``), or None."""
    policy = model.policy
    head = (
        getattr(policy, "action_net", None)
        if hasattr(policy, "action_net")
        else getattr(getattr(policy, "actor", None), "head", None)
    )
    return head if head is not None and hasattr(head, "resample_particles") else None


def _particle_record(model: BaseAlgorithm) -> dict[str, Any]:
    """``{"particles": ...}`` for a PFPN model (resamplings, dead particles, std summary), else ``{}``."""
    head = _particle_head(model)
    if head is None:
        return {}
    std = head.std.detach().cpu()
    return {
        "particles": {
            "resampled_total": int(head.n_resampled),
            "dead_now": int(head.dead_mask().sum()),
            "std_median": float(std.median()),
            "std_min": float(std.min()),
            "std_max": float(std.max()),
        }
    }


def run_jobs(
    jobs: list[Job],
    results: str | Path,
    workers: int | None = 2,
    save_dir: str | None = None,
    tensorboard_log: str | None = None,
    log_dir: str | Path | None = None,
    **engine_options: Any,
) -> list[str]:
    """Run the jobs not yet in ``results`` on an engine and return the keys of those that failed.

    :param jobs: the grid
    :param results: the JSONL results file
    :param workers: jobs at a time (``None`` with the Ray engine: as many as the cluster's CPUs hold)
    :param save_dir: passed to every job
    :param tensorboard_log: passed to every job
    :param log_dir: the local engine's job logs, ``<log_dir>/<key>.log`` (default: next to ``results``)
    :param engine_options: ``engine`` (``"local"`` or ``"ray"``), ``address``, ``cpus_per_job``,
        ``gpus_per_job``, ``retries``, ``runtime_env``, ``progress``, ``checkpoint_dir``,
        ``checkpoint_freq``: see :func:`sb3_pfpn.benchmark.engines.run_grid`
    :return: the keys of the jobs that failed every attempt (the failures file says why)
    """
    return run_grid(
        jobs,
        results,
        workers=workers,
        save_dir=save_dir,
        tensorboard_log=tensorboard_log,
        log_dir=log_dir,
        runner=run_job,
        **engine_options,
    )
