"""Write the deterministic actor (:func:`~sb3_pfpn.export.actor.deterministic_actor`) as ONNX or TorchScript.

Both formats take ``obs`` ``(B, *obs_shape)`` float32 (any batch size) and return ``action``
``(B, *action_shape)`` float32, equal to ``model.predict(obs, deterministic=True)``.

ONNX uses torch's TorchScript-based exporter (``dynamo=False``, no onnxscript needed) at opset
17 by default, and the file is validated with ``onnx.checker.check_model(..., full_check=True)``.
The actor module holds no statistics or resampling code, so the graph has no ``ReduceLogSumExp``
(the op whose opset-17 attribute the checker rejects when a whole PFPN policy is exported).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecNormalize

from sb3_pfpn.export.actor import DeterministicActor, deterministic_actor

__all__ = ["DEFAULT_OPSET", "export_onnx", "export_torchscript", "onnx_predict"]

#: The opset written by default (any opset from 13 on validates for these graphs).
DEFAULT_OPSET = 17
_INPUT, _OUTPUT = "obs", "action"


def _dummy_obs(actor: DeterministicActor, model: BaseAlgorithm | BasePolicy) -> th.Tensor:
    policy = model.policy if isinstance(model, BaseAlgorithm) else model
    shape = policy.observation_space.shape
    assert shape is not None
    return th.zeros((2, *shape), dtype=th.float32)


def _require(module: str, what: str) -> None:
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise ImportError(f"{what} needs {module!r}, which is not installed: pip install 'sb3-pfpn[export]'")


def export_onnx(
    model: BaseAlgorithm | BasePolicy,
    path: str | Path,
    vec_normalize: VecNormalize | None = None,
    clip_actions: bool = True,
    opset: int = DEFAULT_OPSET,
) -> Path:
    """Write the deterministic actor as an ONNX file and validate it.

    :param model: the algorithm or its policy
    :param path: the ``.onnx`` file to write
    :param vec_normalize: fold this ``VecNormalize``'s observation statistics in
    :param clip_actions: clip unsquashed actions to the Box, as ``predict`` does
    :param opset: the ONNX opset
    :return: the path written
    """
    _require("onnx", "export_onnx")
    import onnx

    actor = deterministic_actor(model, vec_normalize=vec_normalize, clip_actions=clip_actions)
    path = Path(path)
    with warnings.catch_warnings():  # torch announces its newer exporter; this one is the one that needs no onnxscript
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.onnx.*")
        warnings.filterwarnings("ignore", message=".*legacy TorchScript-based ONNX export.*")
        th.onnx.export(
            actor,
            (_dummy_obs(actor, model),),
            str(path),
            input_names=[_INPUT],
            output_names=[_OUTPUT],
            dynamic_axes={_INPUT: {0: "batch"}, _OUTPUT: {0: "batch"}},
            opset_version=opset,
            dynamo=False,
        )
    onnx.checker.check_model(onnx.load(str(path)), full_check=True)
    return path


def onnx_predict(path: str | Path, obs: np.ndarray) -> np.ndarray:
    """Run an exported actor under onnxruntime (CPU).

    :param path: the ``.onnx`` file
    :param obs: observations ``(B, *obs_shape)`` (or one observation ``obs_shape``)
    :return: actions ``(B, *action_shape)`` (or ``action_shape`` for one observation)
    """
    _require("onnxruntime", "onnx_predict")
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    expected = session.get_inputs()[0].shape  # ["batch", *obs_shape]
    x = np.asarray(obs, dtype=np.float32)
    single = x.ndim == len(expected) - 1
    out = session.run([_OUTPUT], {_INPUT: x[None] if single else x})[0]
    return out[0] if single else out


def export_torchscript(
    model: BaseAlgorithm | BasePolicy,
    path: str | Path,
    vec_normalize: VecNormalize | None = None,
    clip_actions: bool = True,
) -> Path:
    """Write the deterministic actor as a TorchScript file (``torch.jit.load(path)`` reads it back).

    The actor is traced: it has no data-dependent branch, so the trace is the whole computation
    (no TracerWarning). ``torch.jit`` is deprecated in torch 2.13 (its warning is silenced here) but
    remains the format that libtorch (C++) loads.

    :param model: the algorithm or its policy
    :param path: the ``.pt`` file to write
    :param vec_normalize: fold this ``VecNormalize``'s observation statistics in
    :param clip_actions: clip unsquashed actions to the Box, as ``predict`` does
    :return: the path written
    """
    actor = deterministic_actor(model, vec_normalize=vec_normalize, clip_actions=clip_actions)
    path = Path(path)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, message=r".*torch\.jit.*")
        warnings.filterwarnings("error", category=th.jit.TracerWarning)  # a branch baked in would be a bug
        traced = th.jit.trace(actor, (_dummy_obs(actor, model),))
        th.jit.save(traced, str(path))
    return path
