"""sb3-pfpn-train finds the package's own zoo YAML files: by file name, or when --conf-file is left out."""

from __future__ import annotations

from pathlib import Path

import pytest

from sb3_pfpn.zoo import packaged_conf_dir, resolve_conf_file
from sb3_pfpn.zoo.train import with_conf_file

ROOT = Path(__file__).resolve().parents[1]


def test_the_packaged_folder_holds_every_algorithms_yaml() -> None:
    folder = packaged_conf_dir()
    assert {p.stem for p in folder.glob("*.yml")} == {"a2c", "ddpg", "dpg", "ppo", "sac", "td3", "tqc"}
    # in a source checkout (and an editable install) it is the top-level folder itself
    assert folder.resolve() == (ROOT / "zoo_hyperparams").resolve()


def test_a_bare_file_name_is_read_from_the_package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # no zoo_hyperparams/ here
    packaged = str(packaged_conf_dir() / "sac.yml")
    assert resolve_conf_file("sac", "Pendulum-v1", "sac.yml") == packaged
    assert resolve_conf_file("sac", "Pendulum-v1", "zoo_hyperparams/sac.yml") == packaged
    (tmp_path / "sac.yml").write_text("Pendulum-v1:\n  policy: 'MlpPolicy'\n", encoding="utf-8")
    assert resolve_conf_file("sac", "Pendulum-v1", "sac.yml") == "sac.yml"  # a file that exists wins
    assert resolve_conf_file("sac", "Pendulum-v1", "hyperparams.python_module") == "hyperparams.python_module"
    with pytest.raises(ValueError, match=r"sb3-pfpn ships no 'nope\.yml' \(it ships a2c\.yml"):
        resolve_conf_file("sac", "Pendulum-v1", "nope.yml")


def test_no_conf_file_uses_the_package_yaml_only_when_it_has_the_env() -> None:
    assert resolve_conf_file("dpg", "Pendulum-v1", None) == str(packaged_conf_dir() / "dpg.yml")
    assert resolve_conf_file("ppo", "CartPole-v1", None) is None  # the zoo's own ppo.yml, as usual
    assert resolve_conf_file("qrdqn", "CartPole-v1", None) is None  # no such file in the package


def test_the_argv_handed_to_the_zoo_names_the_resolved_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    sac = str(packaged_conf_dir() / "sac.yml")
    base = ["--algo", "sac", "--env", "Pendulum-v1"]
    assert with_conf_file([*base, "-conf", "sac.yml", "-n", "5"]) == [*base, "-conf", sac, "-n", "5"]
    assert with_conf_file([*base, "--conf-file=sac.yml"]) == [*base, f"--conf-file={sac}"]
    assert with_conf_file([*base, "--conf-file", sac]) == [*base, "--conf-file", sac]
    dpg = ["--algo", "dpg", "--env", "Pendulum-v1"]
    assert with_conf_file(dpg) == [*dpg, "--conf-file", str(packaged_conf_dir() / "dpg.yml")]
    assert with_conf_file(["--algo", "ppo", "--env", "CartPole-v1"]) == ["--algo", "ppo", "--env", "CartPole-v1"]


def test_an_unregistered_env_without_conf_file_is_named_not_a_key_error() -> None:
    from sb3_pfpn.zoo.train import train

    with pytest.raises(SystemExit, match=r"'NoSuchEnv-v0' is not registered with gymnasium"):
        train(["--algo", "ppo", "--env", "NoSuchEnv-v0"])


def test_a_pfpn_knob_at_the_top_level_is_sent_to_policy_kwargs(tmp_path: Path) -> None:
    from sb3_pfpn.zoo.train import train

    conf = tmp_path / "bad.yml"
    conf.write_text("Pendulum-v1:\n  policy: PFPNMlpPolicy\n  n_timesteps: 1000\n  n_particles: 5\n", encoding="utf-8")
    with pytest.raises(SystemExit, match=r"\['n_particles'\] at the top level.*policy_kwargs: \"dict\(n_particles=5\)\""):
        train(["--algo", "ppo", "--env", "Pendulum-v1", "--conf-file", str(conf)])


def test_conf_prints_the_packaged_yaml_path(capsys: pytest.CaptureFixture[str]) -> None:
    from sb3_pfpn.zoo.conf import main

    main(["ppo"])
    path = Path(capsys.readouterr().out.strip())
    assert path.name == "ppo.yml" and path.is_file()
    with pytest.raises(SystemExit, match="ships no zoo hyperparameters for 'nope'"):
        main(["nope"])
