"""Running benchmark jobs: one in this process, or many as parallel subprocesses.

Each finished job appends one JSON line to the results file (under an exclusive file lock, so
parallel workers, and machines sharing a file system, can append to the same file). A job whose
:attr:`~sb3_pfpn.benchmark.grid.Job.key` is already in the file is skipped, so runs from
different sittings add up.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3 import A2C, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization
from torch import nn

from sb3_pfpn.benchmark.grid import Job

__all__ = ["PeriodicEval", "auc", "check_env_id", "load_records", "machine_info", "run_job", "run_jobs"]

ALGO_CLASSES: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "a2c": A2C, "sac": SAC}
_ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh}


class PeriodicEval(BaseCallback):
    """Deterministic evaluation on a separate env at step 0, every ``eval_freq`` steps and at the end.

    The eval env's ``VecNormalize`` statistics (if any) are copied from the training env first.

    :param eval_env: the evaluation env (``VecNormalize(training=False, norm_reward=False)`` when normalised)
    :param eval_freq: env steps (all training envs together) between evaluations
    :param n_episodes: episodes per evaluation
    """

    def __init__(self, eval_env: VecEnv, eval_freq: int, n_episodes: int) -> None:
        super().__init__()
        self.eval_env, self.eval_freq, self.n_episodes = eval_env, eval_freq, n_episodes
        self.next_eval = 0
        self.curve: list[dict[str, float]] = []

    def evaluate(self) -> None:
        """Record one evaluation: mean and std of the episode returns at the current step."""
        sync_envs_normalization(self.training_env, self.eval_env)
        returns, _ = evaluate_policy(
            self.model, self.eval_env, self.n_episodes, deterministic=True, return_episode_rewards=True
        )
        point = {"timesteps": self.num_timesteps, "mean_return": float(np.mean(returns)), "std_return": float(np.std(returns))}
        self.curve.append(point)
        self.logger.record("eval/mean_reward", point["mean_return"])
        self.next_eval += self.eval_freq

    def _on_training_start(self) -> None:
        self.evaluate()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.curve[-1]["timesteps"] != self.num_timesteps:
            self.evaluate()


def auc(curve: list[dict[str, float]]) -> float:
    """Time-averaged mean eval return: the trapezoidal area under the curve divided by its timestep span."""
    x = np.array([p["timesteps"] for p in curve], dtype=float)
    y = np.array([p["mean_return"] for p in curve], dtype=float)
    if len(x) < 2 or x[-1] == x[0]:
        return float(y[-1])
    return float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)) / (x[-1] - x[0]))


def machine_info() -> dict[str, Any]:
    """CPU model and count, versions, the UTC date and the command line."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import sb3_pfpn

    return {
        "cpu_model": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": th.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gym.__version__,
        "sb3_pfpn": sb3_pfpn.__version__,
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "command": shlex.join([sys.executable, *sys.argv]),
    }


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


def load_records(path: str | Path) -> list[dict[str, Any]]:
    """Every record of a JSONL results file (none if it does not exist).

    :param path: the results file
    :raises ValueError: naming the line when a line is not valid JSON (a corrupt file is never rewritten)
    """
    path = Path(path)
    if not path.exists():
        return []
    records = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as error:
            raise ValueError(
                f"{path}:{number} is not valid JSON ({error.msg}); fix or remove that line (the file is left as it is)"
            ) from error
    return records


def append_record(path: str | Path, record: dict[str, Any]) -> None:
    """Append one JSON line under an exclusive lock (safe for concurrent writers)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", encoding="utf-8") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            f.write(json.dumps(record) + "\n")
            f.flush()
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def build_model(job: Job, tensorboard_log: str | None = None) -> tuple[BaseAlgorithm, VecEnv]:
    """The job's model on its training env, and its evaluation env.

    :param job: the job
    :param tensorboard_log: TensorBoard folder, or None
    :return: ``(model, eval_env)``
    """
    check_env_id(job.env_id)
    settings = job.settings()
    env = make_vec_env(job.env_id, n_envs=settings["n_envs"], seed=job.seed)
    eval_env = make_vec_env(job.env_id, n_envs=1, seed=job.seed + 10_000)
    if settings["normalize"] is not None:
        env = VecNormalize(env, **settings["normalize"])
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    policy_kwargs = dict(settings["policy_kwargs"])
    policy_kwargs["activation_fn"] = _ACTIVATIONS[policy_kwargs["activation_fn"]]
    model = ALGO_CLASSES[job.algo](
        job.policy,
        env,
        policy_kwargs=policy_kwargs,
        seed=job.seed,
        device="cpu",
        verbose=0,
        tensorboard_log=tensorboard_log,
        **settings["hyperparams"],
    )
    return model, eval_env


def run_job(job: Job, save_dir: str | None = None, tensorboard_log: str | None = None) -> dict[str, Any]:
    """Train one job with periodic evaluation and return its record (one torch thread).

    :param job: the job
    :param save_dir: if given, the final model (and ``VecNormalize`` statistics) are saved under it
    :param tensorboard_log: if given, TensorBoard logs (with the PFPN scalars) go under it
    :return: the record: the job, its settings, the eval curve, final return, AUC, wall time, machine
    """
    from sb3_pfpn.common.callbacks import PFPNLoggerCallback

    th.set_num_threads(1)
    model, eval_env = build_model(job, tensorboard_log)
    evaluation = PeriodicEval(eval_env, job.eval_freq, job.eval_episodes)
    callbacks: list[BaseCallback] = [evaluation]
    if job.family == "pfpn":
        callbacks.append(PFPNLoggerCallback())
    start = time.perf_counter()
    model.learn(job.timesteps, callback=CallbackList(callbacks), tb_log_name=job.key.replace("/", "_"))
    wall_s = time.perf_counter() - start
    if save_dir is not None:
        target = Path(save_dir) / job.key.replace("/", "_")
        target.mkdir(parents=True, exist_ok=True)
        model.save(target / "model.zip")
        if isinstance(model.get_env(), VecNormalize):
            model.get_env().save(str(target / "vecnormalize.pkl"))
    model.get_env().close()
    eval_env.close()
    return {
        "key": job.key,
        "job": job.to_dict(),
        "label": job.label,
        "settings": job.settings(),
        "curve": evaluation.curve,
        "final_return": evaluation.curve[-1]["mean_return"],
        "auc": auc(evaluation.curve),
        "wall_s": wall_s,
        "steps_per_s": job.timesteps / wall_s,
        "machine": machine_info(),
    }


def run_jobs(
    jobs: list[Job],
    results: str | Path,
    workers: int = 2,
    save_dir: str | None = None,
    tensorboard_log: str | None = None,
    log_dir: str | Path | None = None,
) -> list[str]:
    """Run the jobs not yet in ``results``, ``workers`` subprocesses at a time (each its own command line).

    :param jobs: the grid
    :param results: the JSONL results file (appended to by the jobs themselves)
    :param workers: parallel processes
    :param save_dir: passed to every job
    :param tensorboard_log: passed to every job
    :param log_dir: each job's stdout/stderr goes to ``<log_dir>/<key>.log`` (default: next to ``results``)
    :return: the keys of the jobs that failed (their logs say why)
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    done = {r.get("key") for r in load_records(results)}
    todo = [job for job in jobs if job.key not in done]
    print(f"{len(todo)} jobs to run, {len(jobs) - len(todo)} already in {results}", flush=True)
    log_dir = Path(log_dir) if log_dir is not None else Path(results).parent / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    start = time.perf_counter()

    def launch(job: Job) -> int:
        with (log_dir / (job.key.replace("/", "_") + ".log")).open("w", encoding="utf-8") as log:
            command = job.command(str(results), save_dir=save_dir, tensorboard=tensorboard_log)
            return subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, env=env, check=False).returncode

    failed = []
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(launch, job): job for job in todo}
        for finished, future in enumerate(as_completed(futures), start=1):
            job, code = futures[future], future.result()
            elapsed = time.perf_counter() - start
            status = "ok" if code == 0 else f"FAILED (exit {code}, see {log_dir})"
            eta = elapsed / finished * (len(todo) - finished)
            print(f"[{finished}/{len(todo)}] {job.key}: {status}; {elapsed / 60:.1f} min, ETA {eta / 60:.1f} min", flush=True)
            if code != 0:
                failed.append(job.key)
    return failed
