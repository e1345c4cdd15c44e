"""Pickle-free policy files: the weights as safetensors, the constructor arguments as JSON.

``model.save()`` writes a zip whose ``data`` entry holds cloudpickled objects; loading such a
file from an untrusted source runs whatever code it carries. :func:`save_policy` writes instead

- ``policy.safetensors``: the policy's ``state_dict`` (particles, logits layer, running
  statistics, critics, ...), tensors only;
- ``policy.json``: the policy class and the constructor arguments (spaces, ``net_arch``, the
  PFPN knobs, ...) with every class written as its dotted name, optionally the frozen
  ``VecNormalize`` observation statistics.

:func:`load_policy` rebuilds the policy from these two files without unpickling anything and
trusts nothing it did not check (:mod:`~sb3_pfpn.export.trust`): the manifest's keys, every class
against an explicit allowlist for its role, the constructor's arguments against what the policy
takes, the tensors' keys, dtypes and shapes against the policy's own (before loading any data),
finiteness, the particle counters, and the SHA-256 of both files stored at save time.
"""

from __future__ import annotations

import importlib
import json
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecNormalize

from sb3_pfpn.export.trust import (
    ROLE_OF_ARGUMENT,
    TamperedFileError,
    allowed_classes,
    check_counters,
    check_tensor_header,
    file_sha256,
    manifest_sha256,
)

__all__ = ["FORMAT_VERSION", "MANIFEST_KEYS", "load_policy", "read_manifest", "save_policy"]

#: Version of the JSON layout (2 added the SHA-256 hashes; version-1 files still load, unhashed).
FORMAT_VERSION = 2
#: The keys of ``policy.json`` (any other is refused).
MANIFEST_KEYS = frozenset(
    {"format", "format_version", "policy_class", "algorithm", "constructor", "vec_normalize", "tensors_sha256", "sha256"}
)
WEIGHTS, MANIFEST = "policy.safetensors", "policy.json"
#: Constructor arguments not written: the schedule is a closure and only the optimizer uses it.
_SKIPPED = frozenset({"lr_schedule"})


def _encode(value: Any) -> Any:
    """A JSON-able form of a constructor argument (classes by dotted name, spaces, arrays)."""
    if isinstance(value, type):
        return {"__class__": f"{value.__module__}.{value.__qualname__}"}
    if isinstance(value, spaces.Space):
        return {"__space__": _encode_space(value)}
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _encode(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return {"__tuple__": [_encode(v) for v in value]}
    if isinstance(value, list):
        return [_encode(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(
        f"Cannot write the constructor argument {value!r} ({type(value).__name__}) as JSON; "
        "pickle-free files take classes, spaces, arrays and plain values."
    )


def _encode_space(space: spaces.Space) -> dict[str, Any]:
    if isinstance(space, spaces.Box):
        return {"type": "Box", "low": space.low.tolist(), "high": space.high.tolist(), "dtype": str(space.dtype)}
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist()}
    if isinstance(space, spaces.MultiBinary):
        return {"type": "MultiBinary", "n": _encode(space.n)}
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {k: _encode_space(s) for k, s in space.spaces.items()}}
    raise TypeError(f"Cannot write the space {space!r} as JSON (Box, Discrete, MultiDiscrete, MultiBinary, Dict).")


def _decode_space(data: dict[str, Any]) -> spaces.Space:
    kind = data["type"]
    if kind == "Box":
        dtype = _numeric_dtype(data["dtype"])
        return spaces.Box(np.asarray(data["low"], dtype=dtype), np.asarray(data["high"], dtype=dtype), dtype=dtype)
    if kind == "Discrete":
        return spaces.Discrete(data["n"], start=data["start"])
    if kind == "MultiDiscrete":
        return spaces.MultiDiscrete(data["nvec"])
    if kind == "MultiBinary":
        return spaces.MultiBinary(data["n"])
    if kind == "Dict":
        return spaces.Dict({k: _decode_space(v) for k, v in data["spaces"].items()})
    raise ValueError(f"Unknown space type {kind!r} in a pickle-free policy file")


def _numeric_dtype(name: Any) -> np.dtype:
    """A numeric NumPy dtype by name (bool, int, uint, float); object and other dtypes are refused."""
    try:
        dtype = np.dtype(name)
    except TypeError as error:
        raise TamperedFileError(f"unknown array dtype {name!r} in a pickle-free policy file") from error
    if dtype.kind not in "biuf":
        raise TamperedFileError(f"array dtype {name!r} is not numeric (bool, int, uint, float) in a pickle-free policy file")
    return dtype


def _import_class(name: str, allowed: frozenset[str], role: str) -> type:
    if name not in allowed:
        raise TamperedFileError(
            f"Refusing to import {name!r} as {role}: it is not on the allowlist of {role} classes "
            "(sb3_pfpn.export.trust.allowed_classes). Pass trusted_classes=[TheClass] to load_policy if you trust it."
        )
    module_name, _, qualname = name.rpartition(".")
    obj: Any = importlib.import_module(module_name)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def _decode(value: Any, allowed: dict[str, frozenset[str]], role: str | None = None) -> Any:
    """Decode a constructor argument; ``role``: the allowlist its class must be on (None: any list)."""
    if isinstance(value, list):
        return [_decode(v, allowed, role) for v in value]
    if not isinstance(value, dict):
        return value
    if "__class__" in value:
        if role is not None:
            return _import_class(value["__class__"], allowed[role], role)
        return _import_class(value["__class__"], frozenset().union(*allowed.values()), "an argument")
    if "__space__" in value:
        return _decode_space(value["__space__"])
    if "__ndarray__" in value:
        return np.asarray(value["__ndarray__"], dtype=_numeric_dtype(value["dtype"]))
    if "__tuple__" in value:
        return tuple(_decode(v, allowed, role) for v in value["__tuple__"])
    return {k: _decode(v, allowed, ROLE_OF_ARGUMENT.get(k, role)) for k, v in value.items()}


def save_policy(model: BaseAlgorithm | BasePolicy, folder: str | Path, vec_normalize: VecNormalize | None = None) -> Path:
    """Write ``policy.safetensors`` and ``policy.json`` into ``folder``.

    :param model: the algorithm or its policy
    :param folder: the folder (created if missing)
    :param vec_normalize: also write its observation statistics (mean, var, epsilon, clip_obs)
    :return: the folder
    """
    from safetensors.torch import save_model

    policy = model.policy if isinstance(model, BaseAlgorithm) else model
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arguments = {k: v for k, v in policy._get_constructor_parameters().items() if k not in _SKIPPED}
    manifest: dict[str, Any] = {
        "format": "sb3-pfpn-policy",
        "format_version": FORMAT_VERSION,
        "policy_class": _encode(type(policy)),
        "algorithm": type(model).__name__ if isinstance(model, BaseAlgorithm) else None,
        "constructor": _encode(arguments),
    }
    if vec_normalize is not None and vec_normalize.norm_obs:
        rms: Any = vec_normalize.obs_rms
        manifest["vec_normalize"] = {
            "mean": _encode(np.asarray(rms.mean)),
            "var": _encode(np.asarray(rms.var)),
            "epsilon": float(vec_normalize.epsilon),
            "clip_obs": float(vec_normalize.clip_obs),
        }
    save_model(policy, str(folder / WEIGHTS))
    manifest["tensors_sha256"] = file_sha256(folder / WEIGHTS)
    manifest["sha256"] = manifest_sha256(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    return folder


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The raw ``policy.json`` of a pickle-free policy folder (nothing imported), its keys and hash checked.

    :raises TamperedFileError: when it is not such a file, has unknown keys, or was edited after it was written
    """
    path = Path(folder) / MANIFEST
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise TamperedFileError(f"cannot read {path} as JSON ({error}); it is missing, damaged or truncated") from error
    if not isinstance(manifest, dict) or manifest.get("format") != "sb3-pfpn-policy":
        raise TamperedFileError(f"{folder} is not an sb3-pfpn pickle-free policy folder ({path} has no 'format' of it)")
    version = manifest.get("format_version")
    if version not in (1, FORMAT_VERSION):
        raise TamperedFileError(f"{path} is format version {version!r}; this sb3-pfpn reads versions 1 and {FORMAT_VERSION}")
    if version == 1:
        warnings.warn(f"{path} is a version-1 file: it has no hashes, so edits cannot be detected", stacklevel=2)
    elif manifest.get("sha256") != manifest_sha256(manifest):
        raise TamperedFileError(f"{path} was edited after save_policy wrote it (its content no longer matches its sha256)")
    unknown = sorted(set(manifest) - MANIFEST_KEYS)
    if unknown:
        raise TamperedFileError(f"{path} has unknown keys {unknown}; the keys are {sorted(MANIFEST_KEYS)}")
    stats = manifest.get("vec_normalize")
    if stats is not None:
        try:
            mean = np.asarray(stats["mean"]["__ndarray__"], dtype=np.float64)
            var = np.asarray(stats["var"]["__ndarray__"], dtype=np.float64)
            scalars = np.asarray([stats["epsilon"], stats["clip_obs"]], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as error:
            raise TamperedFileError(f"{path}: 'vec_normalize' is not mean, var, epsilon and clip_obs ({error})") from error
        if not (np.isfinite(mean).all() and np.isfinite(var).all() and np.isfinite(scalars).all()):
            raise TamperedFileError(f"{path}: the VecNormalize statistics hold NaN or infinite values")
        if (var < 0).any() or (scalars <= 0).any():
            raise TamperedFileError(f"{path}: the VecNormalize variance is negative or epsilon/clip_obs not positive")
    return manifest


def load_policy(
    folder: str | Path,
    device: str = "cpu",
    trusted_classes: Iterable[type] = (),
) -> BasePolicy:
    """Rebuild a policy written by :func:`save_policy`, in evaluation mode, without unpickling.

    :param folder: the folder holding ``policy.json`` and ``policy.safetensors``
    :param device: where to put the policy
    :param trusted_classes: classes to trust beyond the allowlist (your own policy, extractor or activation)
    :return: the policy; ``policy.predict(obs, deterministic=True)`` acts as the saved one did
    :raises TamperedFileError: naming what does not hold what ``save_policy`` wrote (see :mod:`~sb3_pfpn.export.trust`)
    """
    from safetensors.torch import load_file

    folder = Path(folder)
    manifest = read_manifest(folder)
    weights = folder / WEIGHTS
    if "tensors_sha256" in manifest and file_sha256(weights) != manifest["tensors_sha256"]:
        raise TamperedFileError(f"{weights} was changed after save_policy wrote it (its sha256 differs from the manifest's)")
    allowed = allowed_classes(trusted_classes)
    policy_class = _decode(manifest["policy_class"], allowed, "policy")
    if not (isinstance(policy_class, type) and issubclass(policy_class, BasePolicy)):
        raise TamperedFileError(f"{policy_class!r} is not an SB3 policy class")
    kwargs = _decode(manifest["constructor"], allowed)
    try:
        policy = policy_class(lr_schedule=lambda _: 0.0, **kwargs)
    except TypeError as error:
        raise TamperedFileError(
            f"{folder / MANIFEST}: {policy_class.__name__} does not take these arguments: {error}"
        ) from error
    extra = sorted(set(kwargs) - set(policy._get_constructor_parameters()))
    if extra:
        raise TamperedFileError(f"{folder / MANIFEST}: arguments {extra} are not {policy_class.__name__}'s")
    expected = policy.state_dict()
    check_tensor_header(weights, expected)
    state = load_file(str(weights), device="cpu")
    check_counters(state, weights)
    policy.load_state_dict(state, strict=True)
    policy.set_training_mode(False)
    return policy.to(device)
