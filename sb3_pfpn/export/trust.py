"""What a pickle-free policy file may contain: an explicit class allowlist and the tensor checks.

:func:`~sb3_pfpn.export.load_policy` reads files that may come from anywhere, so it
trusts nothing it did not check:

- every class the JSON names must be on an explicit list for its role (:func:`allowed_classes`):
  the policy classes the algorithms of SB3, sb3-contrib and sb3_pfpn name, torch's activation
  functions and optimizers, SB3's and sb3_pfpn's features extractors -- never "anything under a
  package", and never ``torch.nn.Identity`` as an activation;
- the tensors must match the freshly built policy's own ``state_dict`` key for key, in dtype and
  shape (read from the safetensors header before any data is loaded, so a huge declared shape
  allocates nothing), be finite, and the particle heads' counters must be non-negative integers
  (``resample_pending`` 0 or 1);
- the manifest stores the SHA-256 of the tensor file and of its own content: a file edited after
  :func:`~sb3_pfpn.export.save_policy` wrote it is refused (a hash is an integrity check
  against edits and damage, not a signature: whoever can write the files can rewrite the hashes).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import torch as th
from torch import nn

__all__ = [
    "ACTIVATIONS",
    "OPTIMIZERS",
    "TamperedFileError",
    "allowed_classes",
    "check_counters",
    "check_tensor_header",
    "dotted",
    "file_sha256",
    "manifest_sha256",
]

#: torch activation functions a policy may name as ``activation_fn``.
ACTIVATIONS: tuple[type[nn.Module], ...] = (
    nn.ReLU,
    nn.Tanh,
    nn.ELU,
    nn.LeakyReLU,
    nn.SELU,
    nn.CELU,
    nn.GELU,
    nn.SiLU,
    nn.Mish,
    nn.Sigmoid,
    nn.Softplus,
    nn.Softsign,
    nn.Hardtanh,
    nn.Hardswish,
    nn.ReLU6,
)
#: torch optimizers a policy may name as ``optimizer_class``.
OPTIMIZERS: tuple[type[th.optim.Optimizer], ...] = (
    th.optim.Adam,
    th.optim.AdamW,
    th.optim.SGD,
    th.optim.RMSprop,
    th.optim.Adagrad,
    th.optim.Adamax,
    th.optim.NAdam,
    th.optim.RAdam,
)
#: Constructor arguments whose class must come from one role's list; any other class must be on some list.
ROLE_OF_ARGUMENT: dict[str, str] = {
    "activation_fn": "activation",
    "optimizer_class": "optimizer",
    "features_extractor_class": "features_extractor",
}


class TamperedFileError(ValueError):
    """A pickle-free policy file that does not hold what :func:`~sb3_pfpn.export.save_policy` wrote."""


def dotted(cls: type) -> str:
    """A class's dotted name, ``module.QualName``."""
    return f"{cls.__module__}.{cls.__qualname__}"


def _policy_classes() -> set[type]:
    """Every policy class an algorithm of SB3, sb3-contrib (if installed) or sb3_pfpn names."""
    import stable_baselines3 as sb3

    import sb3_pfpn  # noqa: F401  (registers the PFPN aliases)
    from sb3_pfpn.dpg.dpg import DPG

    algos: list[Any] = [sb3.A2C, sb3.DDPG, sb3.DQN, sb3.PPO, sb3.SAC, sb3.TD3, DPG]
    try:
        import sb3_contrib as contrib

        algos += [contrib.ARS, contrib.CrossQ, contrib.QRDQN, contrib.RecurrentPPO, contrib.TQC, contrib.TRPO]
    except ImportError:
        pass
    return {policy for algo in algos for policy in algo.policy_aliases.values()}


def _extractor_classes() -> set[type]:
    from stable_baselines3.common import torch_layers

    from sb3_pfpn.common import features

    found = set()
    for module in (torch_layers, features):
        for value in vars(module).values():
            if isinstance(value, type) and issubclass(value, torch_layers.BaseFeaturesExtractor):
                found.add(value)
    return found - {torch_layers.BaseFeaturesExtractor}


def allowed_classes(extra: Iterable[type] = ()) -> dict[str, frozenset[str]]:
    """The allowlist: role -> dotted class names a pickle-free file may name.

    :param extra: further classes to trust (your own policy, extractor or activation), allowed in every role
    :return: ``{"policy": ..., "activation": ..., "optimizer": ..., "features_extractor": ...}``
    """
    more = {dotted(c) for c in extra}
    roles = {
        "policy": {dotted(c) for c in _policy_classes()},
        "activation": {dotted(c) for c in ACTIVATIONS},
        "optimizer": {dotted(c) for c in OPTIMIZERS},
        "features_extractor": {dotted(c) for c in _extractor_classes()},
    }
    return {role: frozenset(names | more) for role, names in roles.items()}


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def manifest_sha256(manifest: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of a manifest's content: every key but the hashes themselves, as canonical JSON."""
    content = {k: v for k, v in manifest.items() if k not in ("sha256", "tensors_sha256")}
    return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


_DTYPES = {"F64": th.float64, "F32": th.float32, "F16": th.float16, "BF16": th.bfloat16, "I64": th.int64}


def check_tensor_header(path: str | Path, expected: Mapping[str, th.Tensor]) -> None:
    """Check a safetensors file's keys, dtypes and shapes against a policy's ``state_dict`` (no data read).

    :param path: the ``policy.safetensors`` file
    :param expected: the freshly built policy's ``state_dict``
    :raises TamperedFileError: naming every key that is missing, unknown, or of another dtype or shape
    """
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            keys = list(f.keys())
            header = {key: (f.get_slice(key).get_dtype(), tuple(f.get_slice(key).get_shape())) for key in keys}
    except (SafetensorError, OSError) as error:
        raise TamperedFileError(f"{path} is not a readable safetensors file ({error}); it is damaged or truncated") from error
    problems = [f"missing tensor {key!r}" for key in expected if key not in header]
    problems += [f"unknown tensor {key!r}" for key in header if key not in expected]
    for key, (dtype, shape) in header.items():
        if key not in expected:
            continue
        want = expected[key]
        if _DTYPES.get(dtype) != want.dtype:
            problems.append(f"{key!r} is {dtype}, the policy's is {want.dtype}")
        if shape != tuple(want.shape):
            problems.append(f"{key!r} has shape {shape}, the policy's has {tuple(want.shape)}")
    if problems:
        raise TamperedFileError(f"{path} does not fit the policy its manifest names: " + "; ".join(problems))


def check_counters(state: Mapping[str, th.Tensor], path: str | Path) -> None:
    """Check loaded tensors: finite everywhere; the particle heads' counters non-negative integers.

    :param state: the loaded ``state_dict``
    :param path: the file, for the messages
    :raises TamperedFileError: naming the entries
    """
    from sb3_pfpn.common.particle_head import COUNTERS

    problems = []
    for key, value in state.items():
        if value.is_floating_point() and not bool(th.isfinite(value).all()):
            problems.append(f"{key!r} holds NaN or infinite values")
            continue
        name = key.rsplit(".", 1)[-1]
        if name in COUNTERS:
            number = float(value)
            if number < 0 or not number.is_integer() or (name == "resample_pending" and number not in (0.0, 1.0)):
                kind = "0 or 1" if name == "resample_pending" else "a non-negative integer"
                problems.append(f"{key!r} is {number!r}, not {kind}")
    if problems:
        raise TamperedFileError(f"{path}: " + "; ".join(problems))
