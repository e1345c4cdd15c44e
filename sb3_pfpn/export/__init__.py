"""Deployment: the deterministic actor as ONNX or TorchScript, and pickle-free policy files.

- :func:`deterministic_actor`: a pure ``nn.Module`` computing ``predict(obs, deterministic=True)``
  from the policy's parts (no SB3, no statistics or resampling code), optionally with a
  ``VecNormalize``'s observation statistics folded in;
- :func:`export_onnx` / :func:`export_torchscript`: that module as a validated ONNX file or a
  TorchScript file; :func:`onnx_predict` runs an ONNX file under onnxruntime;
- :func:`save_policy` / :func:`load_policy`: weights as safetensors and constructor arguments as
  JSON, rebuilt without unpickling anything.

Needs the ``export`` extra (``pip install 'sb3-pfpn[export]'``: onnx, onnxruntime, safetensors).
Guide: docs/guide/deploy.md.
"""

from sb3_pfpn.export.actor import DeterministicActor, ObsNormalizer, ParticleArgmax, ParticleDeterministic, deterministic_actor
from sb3_pfpn.export.formats import DEFAULT_OPSET, export_onnx, export_torchscript, onnx_predict
from sb3_pfpn.export.weights import load_policy, read_manifest, save_policy

__all__ = [
    "DEFAULT_OPSET",
    "DeterministicActor",
    "ObsNormalizer",
    "ParticleArgmax",
    "ParticleDeterministic",
    "deterministic_actor",
    "export_onnx",
    "export_torchscript",
    "load_policy",
    "onnx_predict",
    "read_manifest",
    "save_policy",
]
