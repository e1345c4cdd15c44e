"""Input checks shared by every PFPN policy: each error names the problem and the fix."""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from gymnasium import spaces

__all__ = [
    "GAUSSIAN_ONLY_KWARGS",
    "SAVED_MODEL_MEMBERS",
    "check_box_space",
    "check_particle_kwargs",
    "check_saved_model",
    "check_unknown_kwargs",
]

#: SB3 policy arguments that only make sense for a Gaussian policy; PFPN and DISCRETE policies refuse them.
GAUSSIAN_ONLY_KWARGS = frozenset({"log_std_init", "full_std", "use_expln", "squash_output", "clip_mean"})


def check_box_space(
    action_space: spaces.Space,
    action_range: tuple[float | Sequence[float], float | Sequence[float]] | None = None,
    owner: str = "PFPN policies",
    flatten: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Check that the policy can act in ``action_space`` and return the range to place its actions on.

    :param action_space: the environment's action space; a ``spaces.Box`` of any shape, whose
        ``m = prod(shape)`` entries are the action dimensions (SB3 flattens it the same way and
        reshapes the actions on the way out)
    :param action_range: ``(low, high)`` (scalars, arrays of shape ``(m,)`` or of the Box's shape)
        overriding the Box bounds, required when they are infinite or degenerate
    :param owner: who asks, for the messages (``"PFPN policies"``, ``"Discretized policies"``)
    :param flatten: accept multi-dimensional Boxes (``False``: 1-D only)
    :return: ``low`` and ``high``, float64 arrays of shape ``(m,)``, in the flattened order
    """
    if not isinstance(action_space, spaces.Box):
        raise TypeError(
            f"{owner} need a continuous spaces.Box action space, got {action_space!r}. "
            "For Discrete/MultiDiscrete actions use SB3's own MlpPolicy."
        )
    if not flatten and len(action_space.shape) != 1:
        raise ValueError(
            f"{owner} need a 1-D Box action space, got shape {action_space.shape}. "
            "Reshape it into a 1-D Box with a gymnasium ActionWrapper first."
        )
    if len(action_space.shape) == 0:
        raise ValueError(f"{owner} need a Box with at least one entry, got shape {action_space.shape}.")
    shape = action_space.shape
    m = int(np.prod(shape))
    if action_range is not None:

        def bound(value: float | Sequence[float]) -> np.ndarray:
            array = np.asarray(value, dtype=np.float64)
            if array.shape == shape:  # given in the Box's own shape
                return array.reshape(m).copy()
            return np.broadcast_to(array, (m,)).copy()

        try:
            low, high = bound(action_range[0]), bound(action_range[1])
        except (TypeError, ValueError, IndexError) as err:
            raise ValueError(
                f"action_range must be (low, high) with scalars or arrays of shape ({m},) or {shape}, got {action_range!r}"
            ) from err
        source = "action_range"
    else:
        low = np.asarray(action_space.low, dtype=np.float64).reshape(m)
        high = np.asarray(action_space.high, dtype=np.float64).reshape(m)
        source = "the action space bounds"
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError(
            f"{owner} spread their actions over the action range, but {source} are not finite "
            f"(low={low}, high={high}). Pass policy_kwargs=dict(action_range=(low, high)) with finite values."
        )
    if np.any(high <= low):
        bad = np.nonzero(high <= low)[0].tolist()
        raise ValueError(
            f"{source} are empty or degenerate in dimension(s) {bad} (low={low}, high={high}). "
            "Pass policy_kwargs=dict(action_range=(low, high)) with low < high in every dimension."
        )
    return low, high


def check_particle_kwargs(n_particles: int, resample_interval: int, resample_threshold: float | None) -> None:
    """Validate the particle knobs.

    :param n_particles: particles per dimension, an int >= 2
    :param resample_interval: acted states between resamplings, an int >= 1
    :param resample_threshold: ``None`` or a float in ``(0, 1 / n_particles)``
    """
    if isinstance(n_particles, bool) or not isinstance(n_particles, (int, np.integer)) or n_particles < 2:
        raise ValueError(f"n_particles must be an integer >= 2 (the reference uses 10 or 35), got {n_particles!r}")
    if isinstance(resample_interval, bool) or not isinstance(resample_interval, (int, np.integer)) or resample_interval < 1:
        raise ValueError(
            f"resample_interval must be a positive integer number of acted states, got {resample_interval!r}; "
            "to switch resampling off pass resample=False"
        )
    if resample_threshold is not None and not (0.0 < resample_threshold < 1.0 / n_particles):
        raise ValueError(
            f"resample_threshold must lie in (0, 1/n_particles) = (0, {1.0 / n_particles:.4g}), got "
            f"{resample_threshold!r}; the default (None) is 0.05 / n_particles"
        )


def check_unknown_kwargs(kwargs: dict, known: Iterable[str], owner: str) -> None:
    """Raise a ``TypeError`` listing unknown keyword arguments with close matches.

    :param kwargs: the keyword arguments left over
    :param known: the accepted names
    :param owner: the class name for the message
    """
    if not kwargs:
        return
    known = sorted(known)
    hints = []
    for key in kwargs:
        if key in GAUSSIAN_ONLY_KWARGS:  # no close-match hint: "log_std_init" -> "ortho_init" would mislead
            hints.append(f"{key!r} (Gaussian-only)")
            continue
        close = difflib.get_close_matches(key, known, n=1)
        hints.append(f"{key!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
    raise TypeError(
        f"{owner} got unknown policy_kwargs: {', '.join(hints)}. Accepted: {', '.join(known)}. "
        "Gaussian-only options (log_std_init, full_std, use_expln, squash_output) do not apply to this policy."
    )


#: The members every ``model.save`` zip has (SB3 2.x).
SAVED_MODEL_MEMBERS: tuple[str, ...] = ("data", "policy.pth", "pytorch_variables.pth", "_stable_baselines3_version")
#: Packages whose modules :func:`check_saved_model` may import to look up a saved policy class.
_POLICY_PACKAGES = ("stable_baselines3.", "sb3_contrib.", "sb3_pfpn.")


def _pickled_class_name(serialized: str) -> str | None:
    """``module.Name`` of a base64 pickle that is only a class reference (read from its opcodes, never run)."""
    import base64
    import binascii
    import pickletools

    try:
        ops = list(pickletools.genops(base64.b64decode(serialized)))
    except (binascii.Error, ValueError):
        return None
    allowed = {"PROTO", "FRAME", "SHORT_BINUNICODE", "BINUNICODE", "MEMOIZE", "STACK_GLOBAL", "GLOBAL", "STOP"}
    if any(op.name not in allowed for op, _, _ in ops):
        return None
    strings = [arg for op, arg, _ in ops if op.name in ("SHORT_BINUNICODE", "BINUNICODE")]
    globals_ = [arg for op, arg, _ in ops if op.name == "GLOBAL"]
    if globals_:
        return str(globals_[0]).replace(" ", ".")
    return ".".join(str(s) for s in strings[:2]) if len(strings) == 2 else None


def check_saved_model(path: str | Path, algo: type | None = None) -> None:
    """Check a ``model.save`` zip before loading it: complete, with SB3's members, and of ``algo``.

    SB3's own ``load`` says ``No data found in the saved file`` of a truncated file and fails
    deep inside unpickling for a model of another algorithm; this names the problem. Nothing in
    the file is unpickled: the saved policy class is read from its pickle's opcodes.

    :param path: the ``.zip`` file
    :param algo: the algorithm class that will load it (``PPO``, ``SAC``, ...), or None
    :raises FileNotFoundError: when there is no such file
    :raises ValueError: when it is damaged, truncated, lacks a member, or holds another algorithm's policy
    """
    import json
    import zipfile

    path = Path(path)
    if not path.exists() and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"no saved model at {path}")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            missing = [m for m in SAVED_MODEL_MEMBERS if m not in names]
            if missing:
                raise ValueError(
                    f"{path} is damaged or truncated, or not a model.save zip: it lacks {missing} (a Stable-Baselines3 "
                    f"model has {list(SAVED_MODEL_MEMBERS)})"
                )
            bad = archive.testzip()
            if bad is not None:
                raise ValueError(f"{path} is damaged: the member {bad!r} fails its CRC check")
            data = json.loads(archive.read("data"))
    except zipfile.BadZipFile as error:
        raise ValueError(f"{path} is damaged or truncated: not a complete zip archive ({error})") from error
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{path} is damaged: its 'data' member is not JSON ({error})") from error
    if algo is None:
        return
    name = _pickled_class_name(str(data.get("policy_class", {}).get(":serialized:", "")))
    if name is None or not name.startswith(_POLICY_PACKAGES):
        return  # a class we do not import to look at: SB3's load decides
    import importlib

    module, _, qualname = name.rpartition(".")
    try:
        policy_class = getattr(importlib.import_module(module), qualname)
    except (ImportError, AttributeError):
        return
    bases = tuple(set(getattr(algo, "policy_aliases", {}).values()))
    if bases and not issubclass(policy_class, bases):
        raise ValueError(
            f"{path} holds a {policy_class.__name__} ({name}), which {algo.__name__} does not use; "
            f"load it with the algorithm that saved it (the file's policy is not one of {algo.__name__}'s)"
        )
