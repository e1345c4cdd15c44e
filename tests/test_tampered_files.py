"""Untrusted files: a corpus of tampered pickle-free policy folders and SB3 zips, each refused with
a message naming the problem (never loaded silently, never a bare traceback).

The pickle-free corpus is made from one real saved PFPN PPO policy. Every tamper is tested twice:
as an edit (caught by the SHA-256 hashes the manifest stores) and as an edit whose author also
rewrote the hashes, which the content checks behind the hashes must still refuse.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_pfpn  # noqa: F401  (aliases)
from sb3_pfpn.common.checks import check_saved_model
from sb3_pfpn.export import load_policy, save_policy
from sb3_pfpn.export.trust import TamperedFileError, file_sha256, manifest_sha256

pytest.importorskip("safetensors", reason="the export extra is not installed")
from safetensors.torch import load_file, save_file

HEAD = "action_net"


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    venv = VecNormalize(DummyVecEnv([lambda: __import__("gymnasium").make("Pendulum-v1")]))
    model = PPO("PFPNMlpPolicy", venv, n_steps=64, batch_size=32, seed=0, device="cpu")
    model.learn(128)
    return save_policy(model, tmp_path_factory.mktemp("saved") / "policy", vec_normalize=venv)


def _copy(saved: Path, to: Path) -> Path:
    to.mkdir()
    for name in ("policy.json", "policy.safetensors"):
        (to / name).write_bytes((saved / name).read_bytes())
    return to


def _rehash(folder: Path) -> None:
    """What an author of an edit who also knows the format does: rewrite both hashes."""
    manifest = json.loads((folder / "policy.json").read_text(encoding="utf-8"))
    manifest["tensors_sha256"] = file_sha256(folder / "policy.safetensors")
    manifest["sha256"] = manifest_sha256(manifest)
    (folder / "policy.json").write_text(json.dumps(manifest), encoding="utf-8")


def _tensors(edit: Callable[[dict[str, th.Tensor]], None]) -> Callable[[Path], None]:
    def apply(folder: Path) -> None:
        state = load_file(str(folder / "policy.safetensors"))
        edit(state)
        save_file(state, str(folder / "policy.safetensors"))

    return apply


def _manifest(edit: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def apply(folder: Path) -> None:
        manifest = json.loads((folder / "policy.json").read_text(encoding="utf-8"))
        edit(manifest)
        (folder / "policy.json").write_text(json.dumps(manifest), encoding="utf-8")

    return apply


def _set(state: dict[str, th.Tensor], key: str, value: th.Tensor) -> None:
    state[key] = value


def _huge_shape(folder: Path) -> None:
    """Rewrite the safetensors header so one tensor declares 2^40 rows (its data stays 8 bytes)."""
    raw = (folder / "policy.safetensors").read_bytes()
    size = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + size])
    header[f"{HEAD}.loc"]["shape"] = [2**40, 10]
    text = json.dumps(header).encode()
    (folder / "policy.safetensors").write_bytes(struct.pack("<Q", len(text)) + text + raw[8 + size :])


CORPUS: dict[str, tuple[Callable[[Path], None], str]] = {
    "float32 tensor as float64": (
        _tensors(lambda s: _set(s, f"{HEAD}.loc", s[f"{HEAD}.loc"].double())),
        r"'action_net.loc' is F64, the policy's is torch.float32",
    ),
    "counter as int64": (
        _tensors(lambda s: _set(s, f"{HEAD}.n_acted", th.tensor(5))),
        r"'action_net.n_acted' is I64, the policy's is torch.float64",
    ),
    "NaN particle means": (
        _tensors(lambda s: s[f"{HEAD}.loc"].fill_(float("nan"))),
        r"'action_net.loc' holds NaN or infinite values",
    ),
    "infinite counter": (
        _tensors(lambda s: s[f"{HEAD}.n_acted"].fill_(float("inf"))),
        r"'action_net.n_acted' holds NaN or infinite values",
    ),
    "negative counter": (
        _tensors(lambda s: s[f"{HEAD}.n_acted"].fill_(-5.0)),
        r"'action_net.n_acted' is -5.0, not a non-negative integer",
    ),
    "non-integral counter": (
        _tensors(lambda s: s[f"{HEAD}.n_resampled"].fill_(2.5)),
        r"'action_net.n_resampled' is 2.5, not a non-negative integer",
    ),
    "pending flag not 0 or 1": (
        _tensors(lambda s: s[f"{HEAD}.resample_pending"].fill_(3.0)),
        r"'action_net.resample_pending' is 3.0, not 0 or 1",
    ),
    "unknown tensor": (
        _tensors(lambda s: _set(s, "extra.weight", th.zeros(2))),
        r"unknown tensor 'extra.weight'",
    ),
    "missing tensor": (
        _tensors(lambda s: s.pop(f"{HEAD}.log_std")),
        r"missing tensor 'action_net.log_std'",
    ),
    "wrong shape": (
        _tensors(lambda s: _set(s, f"{HEAD}.loc", th.zeros(1, 12))),
        r"'action_net.loc' has shape \(1, 12\), the policy's has \(1, 10\)",
    ),
    "huge declared shape": (_huge_shape, r"not a readable safetensors file .* damaged or truncated"),
    "truncated tensors": (
        lambda f: (f / "policy.safetensors").write_bytes((f / "policy.safetensors").read_bytes()[:100]),
        r"not a readable safetensors file",
    ),
    "activation swapped for Identity": (
        _manifest(lambda m: m["constructor"].update(activation_fn={"__class__": "torch.nn.modules.linear.Identity"})),
        r"Refusing to import 'torch.nn.modules.linear.Identity' as activation",
    ),
    "policy class os.system": (
        _manifest(lambda m: m.update(policy_class={"__class__": "os.system"})),
        r"Refusing to import 'os.system' as policy",
    ),
    "policy class a torch module": (
        _manifest(lambda m: m.update(policy_class={"__class__": "torch.nn.modules.linear.Linear"})),
        r"Refusing to import 'torch.nn.modules.linear.Linear' as policy",
    ),
    "optimizer swapped for a policy": (
        _manifest(
            lambda m: m["constructor"].update(
                optimizer_class={"__class__": "stable_baselines3.common.policies.ActorCriticPolicy"}
            )
        ),
        r"Refusing to import 'stable_baselines3.common.policies.ActorCriticPolicy' as optimizer",
    ),
    "unknown manifest key": (_manifest(lambda m: m.update(note="hi")), r"unknown keys \['note'\]"),
    "unknown constructor argument": (
        _manifest(lambda m: m["constructor"].update(gain_of_doom=3)),
        r"does not take these arguments|are not PFPNActorCriticPolicy's",
    ),
    "more particles declared": (
        _manifest(lambda m: m["constructor"].update(n_particles=12)),
        r"'action_net.loc' has shape \(1, 10\), the policy's has \(1, 12\)",
    ),
    "object array": (
        _manifest(lambda m: m["constructor"]["action_space"]["__space__"].update(dtype="object")),
        r"array dtype 'object' is not numeric",
    ),
    "NaN VecNormalize mean": (
        _manifest(lambda m: m["vec_normalize"]["mean"]["__ndarray__"].__setitem__(0, float("nan"))),
        r"VecNormalize statistics hold NaN or infinite values",
    ),
}


@pytest.mark.parametrize("rehashed", [False, True], ids=["edited", "edited-and-rehashed"])
@pytest.mark.parametrize("case", list(CORPUS))
def test_a_tampered_pickle_free_folder_is_refused_naming_the_problem(
    saved: Path, tmp_path: Path, case: str, rehashed: bool
) -> None:
    tamper, message = CORPUS[case]
    folder = _copy(saved, tmp_path / "p")
    tamper(folder)
    if rehashed:
        _rehash(folder)
        expected = message
    else:  # the hashes see the edit first
        touched_json = tamper.__qualname__.startswith("_manifest")
        expected = "was edited after save_policy" if touched_json else "was changed after save_policy"
    with pytest.raises(TamperedFileError, match=expected):
        load_policy(folder)


def test_the_untouched_folder_loads_and_a_truncated_manifest_is_named(saved: Path, tmp_path: Path) -> None:
    assert load_policy(saved).action_net.n_particles == 10
    folder = _copy(saved, tmp_path / "p")
    (folder / "policy.json").write_text((saved / "policy.json").read_text(encoding="utf-8")[:50], encoding="utf-8")
    with pytest.raises(TamperedFileError, match=r"cannot read .*policy.json as JSON"):
        load_policy(folder)


@pytest.fixture(scope="module")
def model_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("zip") / "sac.zip"
    SAC("PFPNMlpPolicy", "Pendulum-v1", seed=0, device="cpu").save(path)
    return path


def test_a_complete_zip_of_the_right_algorithm_passes(model_zip: Path) -> None:
    check_saved_model(model_zip, SAC)
    check_saved_model(model_zip.with_suffix(""), SAC)  # SB3's load adds .zip too
    assert np.isfinite(SAC.load(model_zip).predict(np.zeros(3, np.float32))[0]).all()


def test_a_truncated_zip_is_named_damaged(model_zip: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.zip"
    cut.write_bytes(model_zip.read_bytes()[: model_zip.stat().st_size // 2])
    with pytest.raises(ValueError, match=r"cut.zip is damaged or truncated"):
        check_saved_model(cut, SAC)


def test_a_zip_missing_members_is_named(model_zip: Path, tmp_path: Path) -> None:
    import zipfile

    stripped = tmp_path / "stripped.zip"
    with zipfile.ZipFile(model_zip) as source, zipfile.ZipFile(stripped, "w") as target:
        for name in source.namelist():
            if name != "policy.pth":
                target.writestr(name, source.read(name))
    with pytest.raises(ValueError, match=r"lacks \['policy.pth'\]"):
        check_saved_model(stripped, SAC)


def test_a_zip_of_another_algorithm_is_named(model_zip: Path) -> None:
    with pytest.raises(ValueError, match=r"holds a PFPNSACPolicy .* which PPO does not use"):
        check_saved_model(model_zip, PPO)


def test_no_file_is_a_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no saved model"):
        check_saved_model(tmp_path / "nothing.zip", SAC)


def test_a_version_1_folder_without_hashes_still_loads_with_a_warning(saved: Path, tmp_path: Path) -> None:
    folder = _copy(saved, tmp_path / "p")
    manifest = json.loads((folder / "policy.json").read_text(encoding="utf-8"))
    for key in ("sha256", "tensors_sha256"):
        del manifest[key]
    manifest["format_version"] = 1
    (folder / "policy.json").write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.warns(UserWarning, match="version-1 file: it has no hashes"):
        policy = load_policy(folder)
    assert th.equal(policy.action_net.loc, load_policy(saved).action_net.loc)
