"""Resumable benchmark jobs: a periodic checkpoint of everything a run needs to continue.

A checkpoint is a folder ``<checkpoint_dir>/<key with / as _>/current/`` holding

- ``model.zip``: the model as :meth:`~stable_baselines3.common.base_class.BaseAlgorithm.save`
  writes it (policy, optimizer, ``num_timesteps``, the learning-rate schedule's progress);
- ``vecnormalize.pkl``: the training env's ``VecNormalize`` statistics, when it has them;
- ``replay_buffer.pkl``: off-policy algorithms' replay buffer;
- ``rng.pt``: the torch, NumPy and Python random states;
- ``state.json``: the job's key, the step, the evaluation curve so far and the evaluation
  callback's next step, the per-update training statistics, the particles' initial means, the
  wall time spent so far.

It is written on-policy at the start of a rollout (after an update, so nothing collected is
lost) and off-policy after a step, at most every ``checkpoint_freq`` env steps, into
``next/`` first and then swapped in by renames: a run killed at any moment leaves a complete
``current/`` (or, for an instant, ``previous/``), never half of one.

What a resumed run does not restore: the envs' internal state. The training and evaluation envs
are rebuilt and reseeded from the checkpoint's step (``seed + step``, ``seed + 10_000 + step``),
so the episode in progress at the checkpoint is dropped and the envs' random streams differ from
an uninterrupted run's after that point; everything the learner holds is restored exactly.
"""

from __future__ import annotations

import json
import random
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["CHECKPOINT_FILES", "Checkpoint", "CheckpointCallback", "capture_rng", "restore_rng"]

#: The files of a complete checkpoint (the optional ones are written only when there is something to save).
CHECKPOINT_FILES: tuple[str, ...] = ("model.zip", "rng.pt", "state.json")


def capture_rng() -> dict[str, Any]:
    """The torch, NumPy and Python global random states."""
    return {"torch": th.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def restore_rng(states: dict[str, Any]) -> None:
    """Set the global random states that :func:`capture_rng` returned."""
    th.set_rng_state(states["torch"])
    np.random.set_state(states["numpy"])
    random.setstate(states["python"])


class Checkpoint:
    """The checkpoint folder of one job.

    :param folder: ``<checkpoint_dir>/<key with / as _>``
    :param key: the job's key (stored, and checked on load so a folder never resumes another job)
    """

    def __init__(self, folder: str | Path, key: str) -> None:
        self.folder, self.key = Path(folder), key

    @property
    def current(self) -> Path:
        """The complete checkpoint (``current/``, or ``previous/`` if a swap was cut short)."""
        current = self.folder / "current"
        previous = self.folder / "previous"
        return current if current.exists() or not previous.exists() else previous

    def exists(self) -> bool:
        """Whether a complete checkpoint is there."""
        return all((self.current / name).exists() for name in CHECKPOINT_FILES)

    def state(self) -> dict[str, Any]:
        """The checkpoint's ``state.json``.

        :raises ValueError: when the file is not valid JSON or belongs to another job
        """
        path = self.current / "state.json"
        try:
            state = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as error:
            raise ValueError(f"{path} is not valid JSON ({error.msg}); remove {self.folder} to start the job over") from error
        if state.get("key") != self.key:
            raise ValueError(
                f"{path} belongs to job {state.get('key')!r}, not {self.key!r}; remove {self.folder} to start this job over"
            )
        return state

    def save(self, model: BaseAlgorithm, state: dict[str, Any]) -> None:
        """Write a checkpoint of ``model`` and ``state`` (the callbacks' part), then swap it in.

        :param model: the model being trained (its training env may be a ``VecNormalize``)
        :param state: JSON-ready: the evaluation curve, the training statistics, ...
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        staging = self.folder / "next"
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir()
        model.save(staging / "model.zip")
        env = model.get_env()
        if isinstance(env, VecNormalize):
            env.save(str(staging / "vecnormalize.pkl"))
        if isinstance(model, OffPolicyAlgorithm):
            model.save_replay_buffer(staging / "replay_buffer.pkl")
        th.save(capture_rng(), staging / "rng.pt")
        full = {**state, "key": self.key, "num_timesteps": int(model.num_timesteps), "saved": time.time()}
        (staging / "state.json").write_text(json.dumps(full), encoding="utf-8")
        current, previous = self.folder / "current", self.folder / "previous"
        shutil.rmtree(previous, ignore_errors=True)
        if current.exists():
            current.rename(previous)
        staging.rename(current)
        shutil.rmtree(previous, ignore_errors=True)

    def rng(self) -> dict[str, Any]:
        """The random states stored with the checkpoint."""
        return th.load(self.current / "rng.pt", weights_only=False)  # our own file, written by save()


class CheckpointCallback(BaseCallback):
    """Save a :class:`Checkpoint` every ``freq`` env steps, at a point where the run can continue.

    On-policy algorithms are checkpointed at the start of a rollout (right after an update), so a
    resumed run loses no collected data; off-policy ones after a step (with the replay buffer).

    :param checkpoint: where to write
    :param freq: env steps (all training envs together) between checkpoints
    :param state: called at each checkpoint for the JSON part of the state (the curve, statistics, ...)
    :param next_save: the first step at which to save (a resumed run's checkpoint step + ``freq``)
    """

    def __init__(self, checkpoint: Checkpoint, freq: int, state: Any, next_save: int | None = None) -> None:
        super().__init__()
        if not isinstance(freq, int) or freq < 1:
            raise ValueError(f"checkpoint_freq must be a positive integer, got {freq!r}")
        self.checkpoint, self.freq, self.state = checkpoint, freq, state
        self.next_save = freq if next_save is None else next_save

    def _save_if_due(self) -> None:
        if self.num_timesteps >= self.next_save:
            self.checkpoint.save(self.model, self.state())
            self.next_save = (self.num_timesteps // self.freq + 1) * self.freq

    def _on_rollout_start(self) -> None:
        if not isinstance(self.model, OffPolicyAlgorithm):
            self._save_if_due()

    def _on_step(self) -> bool:
        if isinstance(self.model, OffPolicyAlgorithm):
            self._save_if_due()
        return True
