"""Pickle-free policy files: the weights as safetensors, the constructor arguments as JSON.

``model.save()`` writes a zip whose ``data`` entry holds cloudpickled objects; loading such a
file from an untrusted source runs whatever code it carries. :func:`save_policy` writes instead

- ``policy.safetensors``: the policy's ``state_dict`` (particles, logits layer, running
  statistics, critics, ...), tensors only;
- ``policy.json``: the policy class and the constructor arguments (spaces, ``net_arch``, the
  PFPN knobs, ...) with every class written as its dotted name, optionally the frozen
  ``VecNormalize`` observation statistics.

:func:`load_policy` rebuilds the policy from these two files without unpickling anything: it
imports only classes under trusted module prefixes (``torch``, ``stable_baselines3``,
``sb3_contrib``, ``sb3_pfpn`` by default), checks that the policy class is an SB3 policy, calls
its constructor and loads the tensors.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["FORMAT_VERSION", "TRUSTED_PREFIXES", "load_policy", "read_manifest", "save_policy"]

#: Version of the JSON layout (bumped on incompatible changes).
FORMAT_VERSION = 1
#: Module prefixes whose classes :func:`load_policy` may import.
TRUSTED_PREFIXES = ("torch.", "stable_baselines3.", "sb3_contrib.", "sb3_pfpn.")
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
        dtype = np.dtype(data["dtype"])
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


def _import_class(dotted: str, trusted: tuple[str, ...]) -> type:
    if not dotted.startswith(trusted):
        raise ValueError(
            f"Refusing to import {dotted!r}: not under a trusted module prefix {trusted}. "
            "Pass trusted_prefixes=(..., 'yourpackage.') to load_policy if you trust it."
        )
    module_name, _, name = dotted.rpartition(".")
    obj: Any = importlib.import_module(module_name)
    for part in name.split("."):
        obj = getattr(obj, part)
    if not isinstance(obj, type):
        raise ValueError(f"{dotted!r} is not a class")
    return obj


def _decode(value: Any, trusted: tuple[str, ...]) -> Any:
    if isinstance(value, list):
        return [_decode(v, trusted) for v in value]
    if not isinstance(value, dict):
        return value
    if "__class__" in value:
        return _import_class(value["__class__"], trusted)
    if "__space__" in value:
        return _decode_space(value["__space__"])
    if "__ndarray__" in value:
        return np.asarray(value["__ndarray__"], dtype=np.dtype(value["dtype"]))
    if "__tuple__" in value:
        return tuple(_decode(v, trusted) for v in value["__tuple__"])
    return {k: _decode(v, trusted) for k, v in value.items()}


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
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    save_model(policy, str(folder / WEIGHTS))
    return folder


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The raw ``policy.json`` of a pickle-free policy folder (nothing imported)."""
    manifest = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    if manifest.get("format") != "sb3-pfpn-policy" or manifest.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{folder} is not a version-{FORMAT_VERSION} sb3-pfpn pickle-free policy folder")
    return manifest


def load_policy(folder: str | Path, device: str = "cpu", trusted_prefixes: tuple[str, ...] = TRUSTED_PREFIXES) -> BasePolicy:
    """Rebuild a policy written by :func:`save_policy`, in evaluation mode, without unpickling.

    :param folder: the folder holding ``policy.json`` and ``policy.safetensors``
    :param device: where to put the policy
    :param trusted_prefixes: module prefixes whose classes may be imported
    :return: the policy; ``policy.predict(obs, deterministic=True)`` acts as the saved one did
    """
    from safetensors.torch import load_model

    manifest = read_manifest(folder)
    policy_class = _decode(manifest["policy_class"], trusted_prefixes)
    if not issubclass(policy_class, BasePolicy):
        raise ValueError(f"{policy_class!r} is not an SB3 policy class")
    kwargs = _decode(manifest["constructor"], trusted_prefixes)
    policy = policy_class(lr_schedule=lambda _: 0.0, **kwargs)
    load_model(policy, str(Path(folder) / WEIGHTS), strict=True, device="cpu")
    policy.set_training_mode(False)
    return policy.to(device)
