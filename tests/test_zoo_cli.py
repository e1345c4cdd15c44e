"""rl_zoo3 workflow: the unmodified zoo CLI with PFPN, the package's entry points with DPG, Optuna, pre-training checks.

Subprocess tests run the real scripts on Pendulum-v1 for a few hundred steps, with their own
small YAML files (never ``zoo_hyperparams/``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import optuna
import pytest
from rl_zoo3 import hyperparams_opt
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.sac.policies import SACPolicy
from zoo_subprocess import ENV, TINY_SAC_YAML

from sb3_pfpn import DPG, PFPNActorCriticPolicy
from sb3_pfpn.sac.policies import PFPNSACPolicy
from sb3_pfpn.td3.policies import PFPNTD3Policy
from sb3_pfpn.zoo import add_dpg_to_zoo, add_pfpn_search, check_hyperparams, load_hyperparams, sample_dpg_params
from sb3_pfpn.zoo.enjoy import enjoy
from sb3_pfpn.zoo.optimize import ACTOR_STEP_SIZES, CRITIC_STEP_SIZES, PFPN_PARAMS, sample_pfpn_params
from sb3_pfpn.zoo.train import parse_zoo_train_args, prepare_zoo_train, split_pfpn_params, train

QUIET = ["--num-threads", "1", "--eval-freq", "-1", "--verbose", "0", "-f", "logs"]
SAC_ARGS = {"using_her_replay_buffer": False, "her_kwargs": {}}


def write_yaml(path: Path, text: str) -> str:
    """Write a dedented zoo YAML file and return its path.

    :param path: the file
    :param text: its content
    :return: ``str(path)``
    """
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return str(path)


def run(module: str, *args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    """Run ``python -m module args`` in ``cwd`` (one thread, no GPU).

    :param module: the module to run (``rl_zoo3.train``, ``sb3_pfpn.zoo.train``, ...)
    :param args: its arguments
    :param cwd: the working directory
    :param check: assert a zero exit status
    :return: the finished process
    """
    result = subprocess.run(
        [sys.executable, "-m", module, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=300
    )
    if check:
        assert result.returncode == 0, f"{module} {' '.join(args)} failed:\n{result.stdout[-2000:]}\n{result.stderr[-3000:]}"
    return result


@pytest.fixture
def zoo_tables(monkeypatch: pytest.MonkeyPatch) -> None:
    """Give every test its own copy of the zoo's sampler and converter entries it may rewrite."""
    for table in (hyperparams_opt.HYPERPARAMS_SAMPLER, hyperparams_opt.HYPERPARAMS_CONVERTER):
        for key in list(table):
            monkeypatch.setitem(table, key, table[key])
    add_dpg_to_zoo()


# ----- the unmodified zoo CLI -------------------------------------------------------------
def test_unmodified_zoo_trains_and_enjoys_a_pfpn_policy(tmp_path: Path) -> None:
    conf = write_yaml(
        tmp_path / "ppo.yml",
        """
        Pendulum-v1:
          n_timesteps: 512
          policy: 'PFPNMlpPolicy'
          n_envs: 2
          n_steps: 128
          batch_size: 128
          n_epochs: 1
          policy_kwargs: "dict(n_particles=7, net_arch=[32])"
        """,
    )
    zoo = ["--algo", "ppo", "--env", "Pendulum-v1", "--gym-packages", "sb3_pfpn"]
    run("rl_zoo3.train", *zoo, "--conf-file", conf, "--seed", "0", *QUIET, cwd=tmp_path)
    saved = tmp_path / "logs" / "ppo" / "Pendulum-v1_1" / "Pendulum-v1.zip"
    assert saved.is_file()
    model = PPO.load(saved)
    assert isinstance(model.policy, PFPNActorCriticPolicy)
    assert model.policy.n_particles == 7  # the YAML's policy_kwargs reached the model
    assert model.num_timesteps >= 512
    out = run("rl_zoo3.enjoy", *zoo, "-f", "logs", "--no-render", "-n", "200", "--num-threads", "1", cwd=tmp_path)
    assert "Episode Reward" in out.stdout  # one full 200-step episode was played


ZOO_CLASSES = {"a2c": "A2C", "sac": "SAC", "td3": "TD3", "ddpg": "DDPG", "tqc": "TQC"}


@pytest.mark.parametrize("algo", sorted(ZOO_CLASSES))
def test_unmodified_zoo_trains_and_enjoys_the_packaged_yaml(algo: str, tmp_path: Path) -> None:
    """The project's own ``zoo_hyperparams/<algo>.yml`` Pendulum entry, through the unmodified zoo CLI.

    Only the budget is cut (``-n``, and ``learning_starts`` for the off-policy algorithms).
    """
    conf = str(Path(__file__).parents[1] / "zoo_hyperparams" / f"{algo}.yml")
    zoo = ["--algo", algo, "--env", "Pendulum-v1", "--gym-packages", "sb3_pfpn"]
    params = [] if algo == "a2c" else ["-params", "learning_starts:64"]
    run("rl_zoo3.train", *zoo, "--conf-file", conf, "-n", "128", *params, "--seed", "0", *QUIET, cwd=tmp_path)
    saved = tmp_path / "logs" / algo / "Pendulum-v1_1" / "Pendulum-v1.zip"
    code = (
        "import sys, json; from rl_zoo3.utils import ALGOS; m = ALGOS[sys.argv[1]].load(sys.argv[2]); "
        "print(json.dumps([type(m).__name__, type(m.policy).__name__, m.num_timesteps]))"
    )
    loaded = subprocess.run([sys.executable, "-c", code, algo, str(saved)], capture_output=True, text=True, check=True)
    name, policy, steps = json.loads(loaded.stdout.strip().splitlines()[-1])
    assert name == ZOO_CLASSES[algo] and policy.startswith("PFPN") and steps >= 128
    out = run("rl_zoo3.enjoy", *zoo, "-f", "logs", "--no-render", "-n", "200", "--num-threads", "1", cwd=tmp_path)
    assert "Episode Reward" in out.stdout


# ----- the package's entry points ---------------------------------------------------------
def test_package_entry_points_train_and_enjoy_dpg(tmp_path: Path) -> None:
    conf = write_yaml(
        tmp_path / "dpg.yml",
        """
        Pendulum-v1:
          n_timesteps: 300
          policy: 'MlpPolicy'
          alpha_theta: !!float 1e-4
          alpha_w: !!float 1e-3
          alpha_v: !!float 1e-3
          noise_type: 'normal'
          noise_std: 0.2
          policy_kwargs: "dict(net_arch=[16], value_net_arch=[16])"
        """,
    )
    dpg = ["--algo", "dpg", "--env", "Pendulum-v1"]
    run("sb3_pfpn.zoo.train", *dpg, "--conf-file", conf, "--seed", "0", *QUIET, cwd=tmp_path)
    saved = tmp_path / "logs" / "dpg" / "Pendulum-v1_1" / "Pendulum-v1.zip"
    model = DPG.load(saved, env=gym.make("Pendulum-v1"))
    assert model.num_timesteps == 300
    assert (model.alpha_theta, model.alpha_w) == (1e-4, 1e-3)
    assert model.action_noise._sigma.tolist() == [0.2]  # the zoo's noise_type/noise_std reached DPG
    assert [layer.out_features for layer in model.policy.actor.modules() if hasattr(layer, "out_features")] == [16, 1]
    out = run("sb3_pfpn.zoo.enjoy", *dpg, "-f", "logs", "--no-render", "-n", "200", "--num-threads", "1", cwd=tmp_path)
    assert "Episode Reward" in out.stdout


def test_entry_point_stops_before_training_on_bad_input(tmp_path: Path) -> None:
    conf = write_yaml(
        tmp_path / "ppo.yml",
        """
        Pendulum-v1:
          n_timesteps: 1000
          policy: 'PFPNMlpPolicy'
          policy_kwargs: "dict(n_particle=5)"
        """,
    )
    script = Path(sys.executable).parent / "sb3-pfpn-train"  # the console script, when installed
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "sb3_pfpn.zoo.train"]
    result = subprocess.run(
        [*command, "--algo", "ppo", "--env", "Pendulum-v1", "--conf-file", conf, *QUIET],
        cwd=tmp_path,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode != 0
    assert "'n_particle' (did you mean 'n_particles'?)" in result.stderr
    assert "Traceback" not in result.stderr  # a message, not a crash
    assert not (tmp_path / "logs").exists()  # nothing was created


# ----- Optuna -----------------------------------------------------------------------------
def test_two_workers_share_one_study_and_search_the_pfpn_knobs(tmp_path: Path, zoo_tables: None) -> None:
    conf = write_yaml(
        tmp_path / "sac.yml",
        TINY_SAC_YAML,
    )
    storage = tmp_path / "optuna" / "study.log"
    common = ["--algo", "sac", "--env", "Pendulum-v1", "--conf-file", conf, "-optimize", "--n-trials", "2"]
    common += ["--storage", str(storage), "--study-name", "pfpn", "--n-evaluations", "1", "--eval-episodes", "1"]
    common += ["--no-optim-plots", "--num-threads", "1", "-f", "logs", "--verbose", "0"]
    workers = [
        subprocess.Popen(
            [sys.executable, "-m", "sb3_pfpn.zoo.train", *common, "--seed", str(seed)],
            cwd=tmp_path,
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for seed in (1, 2)
    ]
    for worker in workers:
        out, err = worker.communicate(timeout=300)
        assert worker.returncode == 0, f"{out[-2000:]}\n{err[-3000:]}"
    study = optuna.load_study(
        study_name="pfpn", storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))
    )
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(trials) == 4  # 2 trials from each worker, in one study
    for trial in trials:
        assert set(PFPN_PARAMS) <= set(trial.params)  # temperature too: SAC's actor is stochastic
        assert {"learning_rate", "net_arch"} <= set(trial.params)  # next to the zoo's own search space
        assert trial.user_attrs["resample_threshold"] == pytest.approx(
            trial.params["resample_threshold_scale"] / trial.params["n_particles"]
        )
    # --trial-id: the converter turns a stored trial back into a model with its knobs
    add_pfpn_search("sac", PFPNSACPolicy, {"n_particles": 5})
    params = trials[-1].params
    hyperparams = hyperparams_opt.HYPERPARAMS_CONVERTER["sac"](params)
    model = SAC("PFPNMlpPolicy", "Pendulum-v1", buffer_size=10, **hyperparams)
    assert model.policy.n_particles == params["n_particles"]
    assert model.policy.actor.temperature == params["temperature"]
    assert model.learning_rate == params["learning_rate"]


def test_pfpn_sampler_wraps_the_zoos_and_gaussian_policies_keep_it(zoo_tables: None) -> None:
    zoo_sac = hyperparams_opt.sample_sac_params
    base = {"n_particles": 4, "action_range": (-1.0, 1.0), "learn_std": False}
    assert add_pfpn_search("sac", PFPNSACPolicy, base)
    assert hyperparams_opt.HYPERPARAMS_SAMPLER["sac"] is not zoo_sac
    assert add_pfpn_search("sac", PFPNSACPolicy, base)  # a second call re-wraps the zoo's function, not the wrapper
    assert hyperparams_opt.HYPERPARAMS_SAMPLER["sac"].zoo_function is zoo_sac
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    hyperparams = hyperparams_opt.HYPERPARAMS_SAMPLER["sac"](trial, 1, 1, dict(SAC_ARGS))
    kwargs = hyperparams["policy_kwargs"]
    assert kwargs["n_particles"] == trial.params["n_particles"]  # sampled over the YAML's 4
    assert kwargs["learn_std"] is False  # the YAML's other entries survive
    assert kwargs["net_arch"] in ([64, 64], [256, 256], [400, 300])  # the zoo's own choice
    assert 0 < kwargs["resample_threshold"] < 1 / kwargs["n_particles"]
    assert 0.1 <= kwargs["temperature"] <= 2.0
    assert {"learning_rate", "tau", "batch_size"} <= set(hyperparams)
    # a Gaussian policy gets the zoo's sampler back, unchanged
    assert not add_pfpn_search("sac", SACPolicy)
    assert hyperparams_opt.HYPERPARAMS_SAMPLER["sac"] is zoo_sac


def test_pfpn_params_search_only_the_named_knobs_and_keep_the_yaml(tmp_path: Path, zoo_tables: None) -> None:
    conf = write_yaml(
        tmp_path / "sac.yml",
        """
        Pendulum-v1:
          n_timesteps: 300
          policy: 'PFPNMlpPolicy'
          learning_rate: !!float 1e-3
          learning_starts: 260
          buffer_size: 1000
          policy_kwargs: "dict(n_particles=5, learn_std=False)"
        """,
    )
    argv = ["--algo", "sac", "--env", "Pendulum-v1", "--conf-file", conf, "-optimize", "--n-trials", "1"]
    names, rest = split_pfpn_params([*argv[:6], "--pfpn-params", "temperature", "resample_threshold_scale", *argv[6:]])
    assert names == ["temperature", "resample_threshold_scale"] and rest == argv  # the zoo never sees the flag
    prepare_zoo_train(rest, names)
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3)).ask()
    hyperparams = hyperparams_opt.HYPERPARAMS_SAMPLER["sac"](trial, 1, 1, dict(SAC_ARGS))
    assert set(trial.params) == {"temperature", "resample_threshold_scale"}  # none of the zoo's SAC space
    assert set(hyperparams) == {"policy_kwargs"}  # the zoo's objective keeps the YAML's learning_rate & co.
    kwargs = hyperparams["policy_kwargs"]
    assert kwargs["n_particles"] == 5 and kwargs["learn_std"] is False  # the YAML's, not searched
    assert kwargs["resample_threshold"] == pytest.approx(trial.params["resample_threshold_scale"] / 5)
    # --trial-id of such a study: only the knobs come back, over the YAML's policy_kwargs
    restored = hyperparams_opt.HYPERPARAMS_CONVERTER["sac"](trial.params)
    assert restored == {"policy_kwargs": kwargs}
    model = SAC("PFPNMlpPolicy", "Pendulum-v1", buffer_size=10, **restored)
    assert model.policy.actor.temperature == trial.params["temperature"]


def test_pfpn_params_end_to_end_searches_two_knobs(tmp_path: Path) -> None:
    conf = write_yaml(
        tmp_path / "sac.yml",
        TINY_SAC_YAML,
    )
    storage = tmp_path / "study.log"
    run(
        "sb3_pfpn.zoo.train",
        *["--algo", "sac", "--env", "Pendulum-v1", "--conf-file", conf, "-optimize", "--n-trials", "2"],
        *["--pfpn-params", "n_particles", "temperature", "--storage", str(storage), "--study-name", "knobs"],
        *["--n-evaluations", "1", "--eval-episodes", "1", "--no-optim-plots", "--num-threads", "1", "-f", "logs"],
        cwd=tmp_path,
    )
    study = optuna.load_study(
        study_name="knobs", storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))
    )
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(trials) == 2
    assert all(set(trial.params) == {"n_particles", "temperature"} for trial in trials)


@pytest.mark.parametrize(
    ("yaml_policy", "algo", "extra", "message"),
    [
        ("PFPNMlpPolicy", "sac", ["-optimize", "--pfpn-params", "n_particle"], r"\['n_particle'\] not searchable"),
        ("PFPNMlpPolicy", "td3", ["-optimize", "--pfpn-params", "temperature"], r"\['temperature'\] not searchable"),
        ("PFPNMlpPolicy", "sac", ["--pfpn-params", "temperature"], "add -optimize, or drop --pfpn-params"),
        ("PFPNMlpPolicy", "sac", ["-optimize", "--pfpn-params"], "needs at least one knob name"),
        ("PFPNMlpPolicy", "sac", ["-optimize", "--pfpn-params", "temperature", "temperature"], "needs distinct names"),
        ("MlpPolicy", "sac", ["-optimize", "--pfpn-params", "n_particles"], "is not a PFPN policy"),
    ],
)
def test_pfpn_params_refuses_bad_input(
    yaml_policy: str, algo: str, extra: list[str], message: str, tmp_path: Path, zoo_tables: None
) -> None:
    conf = write_yaml(tmp_path / f"{algo}.yml", f"Pendulum-v1:\n  n_timesteps: 300\n  policy: '{yaml_policy}'\n")
    with pytest.raises(SystemExit, match=message):
        train(["--algo", algo, "--env", "Pendulum-v1", "--conf-file", conf, *extra])
    assert not (tmp_path / "logs").exists()


def test_deterministic_pfpn_actors_search_no_temperature(zoo_tables: None) -> None:
    fixed = optuna.trial.FixedTrial({"n_particles": 10, "resample_interval": 5_000, "resample_threshold_scale": 0.05})
    assert sample_pfpn_params(fixed, PFPNTD3Policy) == {
        "n_particles": 10,
        "resample_interval": 5_000,
        "resample_threshold": pytest.approx(0.005),
    }
    assert add_pfpn_search("td3", PFPNTD3Policy)
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1)).ask()
    hyperparams = hyperparams_opt.HYPERPARAMS_SAMPLER["td3"](trial, 1, 1, dict(SAC_ARGS))
    assert "temperature" not in trial.params
    model = TD3("PFPNMlpPolicy", "Pendulum-v1", buffer_size=10, **hyperparams)  # the sample builds a model
    assert model.policy.n_particles == trial.params["n_particles"]


def test_dpg_sampler_uses_log_grids_and_builds_a_model(zoo_tables: None) -> None:
    assert hyperparams_opt.HYPERPARAMS_SAMPLER["dpg"] is sample_dpg_params
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    hyperparams = hyperparams_opt.HYPERPARAMS_SAMPLER["dpg"](trial, 1, 1, {})
    assert hyperparams["alpha_theta"] in ACTOR_STEP_SIZES and hyperparams["alpha_u"] in ACTOR_STEP_SIZES
    assert hyperparams["alpha_w"] in CRITIC_STEP_SIZES and hyperparams["alpha_v"] in CRITIC_STEP_SIZES
    assert hyperparams_opt.HYPERPARAMS_CONVERTER["dpg"](trial.params) == hyperparams
    model = DPG("MlpPolicy", "Pendulum-v1", **hyperparams)
    assert model.alpha_w == hyperparams["alpha_w"] and model.natural == hyperparams["natural"]


# ----- pre-training checks ----------------------------------------------------------------
PFPN_PPO = {"n_timesteps": 1000, "policy": "PFPNMlpPolicy", "n_envs": 2, "normalize": True}


@pytest.mark.parametrize(
    ("hyperparams", "algo", "message"),
    [
        ({**PFPN_PPO, "policy": "PFPNMlp"}, "ppo", "Unknown policy 'PFPNMlp' (did you mean 'PFPNMlpPolicy'?)"),
        ({**PFPN_PPO, "policy": "PFPNMlpLstmPolicy"}, "ppo", "PFPNMultiInputPolicy"),  # lists the valid aliases
        ({**PFPN_PPO, "policy_kwargs": "dict(n_particle=5)"}, "ppo", "'n_particle' (did you mean 'n_particles'?)"),
        ({**PFPN_PPO, "policy_kwargs": "dict(n_particles=1)"}, "ppo", "n_particles must be an integer >= 2"),
        ({**PFPN_PPO, "policy_kwargs": "dict(log_std_init=-1)"}, "ppo", "log_std_init"),
        ({**PFPN_PPO, "policy_kwargs": "dict(temperature=0.5)"}, "td3", "'temperature'"),  # deterministic actor
        ({**PFPN_PPO, "policy": "MlpPolicy", "policy_kwargs": "dict(n_particles=5)"}, "ppo", "not a PFPN policy"),
        ({**PFPN_PPO, "policy": "DiscretizedMlpPolicy", "policy_kwargs": "dict(log_std_init=-1)"}, "ppo", "log_std_init"),
        ({**PFPN_PPO, "policy": "DiscretizedMlpPolicy", "policy_kwargs": "dict(n_bin=5)"}, "a2c", "did you mean 'n_bins'"),
        ({**PFPN_PPO, "policy": "MlpPolicy", "policy_kwargs": {"net_arc": [64]}}, "sac", "did you mean 'net_arch'"),
        ({**PFPN_PPO, "policy_kwargs": "dict(n_particles="}, "ppo", "not a valid Python expression"),
        ({**PFPN_PPO, "n_step": 64}, "ppo", "'n_step' (did you mean 'n_steps'?)"),
        ({**PFPN_PPO, "normalize_kwargs": {"norm_obs": True}}, "ppo", "'normalize_kwargs'"),
        ({**PFPN_PPO, "seed": 3}, "ppo", "seed (--seed)"),
        ({**PFPN_PPO, "learning_rate": 1e-3}, "dpg", "DPG does not take: 'learning_rate'"),
        ({**PFPN_PPO, "policy": "MlpPolicy", "alpha_theta": "lin_1e-3"}, "dpg", "give a number"),
        ({k: v for k, v in PFPN_PPO.items() if k != "policy"}, "ppo", "no 'policy' key"),
        ({k: v for k, v in PFPN_PPO.items() if k != "n_timesteps"}, "ppo", "no 'n_timesteps' key"),
        ({**PFPN_PPO, "noise_type": "normal"}, "sac", "noise_type without noise_std"),
        ({**PFPN_PPO, "noise_std": 0.1}, "sac", "noise_std without noise_type"),
        ({**PFPN_PPO, "env_kwargs": "dict(max_episode_steps=5000)"}, "ppo", "env_kwargs as 'dict(max_episode_steps=5000)'"),
        ({**PFPN_PPO, "policy": "stable_baselines3.sac.policies.SACPolicy"}, "ppo", "is not a policy for PPO"),
        ({**PFPN_PPO, "policy": "sb3_pfpn.NoSuchPolicy"}, "ppo", "Cannot import the policy class"),
        (PFPN_PPO, "ppx", "Unknown algorithm 'ppx' (did you mean 'ppo'?)"),
    ],
)
def test_check_hyperparams_refuses_bad_input(hyperparams: dict, algo: str, message: str) -> None:
    with pytest.raises(ValueError) as error:
        check_hyperparams(dict(hyperparams), algo, "Pendulum-v1")
    assert message in str(error.value)


@pytest.mark.parametrize(
    ("hyperparams", "algo"),
    [
        ({**PFPN_PPO, "policy_kwargs": "dict(n_particles=5, action_range=(-1, 1), activation_fn=nn.ReLU)"}, "ppo"),
        ({**PFPN_PPO, "policy": "sb3_pfpn.common.policies.PFPNActorCriticPolicy", "env_wrapper": "x"}, "a2c"),
        ({**PFPN_PPO, "policy_kwargs": "dict(temperature=0.5, n_particles=3)", "noise_type": None}, "sac"),
        ({**PFPN_PPO, "policy": "LinearPolicy", "alpha_theta": 1e-3, "noise_type": "normal", "noise_std": 0.1}, "dpg"),
        ({**PFPN_PPO, "policy": "MlpPolicy", "policy_kwargs": "dict(log_std_init=-1, net_arch=[8])"}, "ppo"),
        ({**PFPN_PPO, "env_kwargs": {"max_episode_steps": 5000}}, "ppo"),
    ],
)
def test_check_hyperparams_accepts_good_input(hyperparams: dict, algo: str) -> None:
    check_hyperparams(dict(hyperparams), algo, "Pendulum-v1")


def test_check_hyperparams_refuses_an_unregistered_env() -> None:
    with pytest.raises(ValueError, match=r"'Pendulm-v1' is not registered.*'Pendulum-v1'.*--gym-packages"):
        check_hyperparams(dict(PFPN_PPO), "ppo", "Pendulm-v1")
    check_hyperparams({**PFPN_PPO, "policy": "MlpPolicy"}, "dpg", "sb3_pfpn/PuddleWorld-v0")  # registered by import


def test_load_hyperparams_reads_the_entry_as_the_zoo_does(tmp_path: Path) -> None:
    conf = write_yaml(
        tmp_path / "ppo.yml",
        """
        Pendulum-v1:
          n_timesteps: !!float 1e4
          policy: 'PFPNMlpPolicy'
        default:
          n_timesteps: 10
          policy: 'MlpPolicy'
        """,
    )
    assert load_hyperparams("ppo", "Pendulum-v1", conf, {"n_steps": 64}) == {
        "n_timesteps": 1e4,
        "policy": "PFPNMlpPolicy",
        "n_steps": 64,
    }
    assert load_hyperparams("ppo", "MountainCarContinuous-v0", conf)["policy"] == "MlpPolicy"  # the default entry
    assert load_hyperparams("ppo", "Pendulum-v1")["policy"] == "MlpPolicy"  # the zoo's own ppo.yml
    no_default = write_yaml(tmp_path / "sac.yml", "Pendulum-v1:\n  policy: 'MlpPolicy'\n")
    with pytest.raises(ValueError, match="no entry for 'CartPole-v1' \\(entries: Pendulum-v1\\)"):
        load_hyperparams("sac", "CartPole-v1", no_default)
    with pytest.raises(ValueError, match="does not exist"):
        load_hyperparams("sac", "Pendulum-v1", str(tmp_path / "missing.yml"))
    with pytest.raises(ValueError, match="ships no hyperparameters for 'dpg': pass --conf-file"):
        load_hyperparams("dpg", "Pendulum-v1")


def test_entry_points_parse_as_the_zoo_and_exit_with_the_message() -> None:
    argv = ["--seed", "3", "--algo", "sac", "-params", "learning_rate:0.01", "tau:0.02", "--env", "Pendulum-v1", "-n", "9"]
    args = parse_zoo_train_args(argv)
    assert (args.algo, args.env, args.conf_file) == ("sac", "Pendulum-v1", None)
    assert args.hyperparams == {"learning_rate": 0.01, "tau": 0.02}  # the zoo's StoreDict parsing
    assert not args.optimize_hyperparameters
    with pytest.raises(SystemExit, match="sb3-pfpn-train: error: Unknown algorithm 'ppx'"):
        train(["--algo", "ppx", "--env", "Pendulum-v1"])
    with pytest.raises(SystemExit, match="sb3-pfpn-enjoy: error: Environment 'Nope-v0' is not registered"):
        enjoy(["--algo", "dpg", "--env", "Nope-v0"])
    with pytest.raises(SystemExit, match="Cannot import --gym-packages 'no_such_module'"):
        enjoy(["--algo", "dpg", "--env", "Pendulum-v1", "--gym-packages", "no_such_module"])


# ----- the study table ----------------------------------------------------------------------
def test_study_table_lists_every_trial_best_first_and_refuses_a_missing_study(tmp_path: Path) -> None:
    from sb3_pfpn.zoo.study import main, study_rows, study_table

    storage = str(tmp_path / "study.log")
    study = optuna.create_study(
        study_name="knobs",
        direction="maximize",
        storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage)),
    )
    values = {5: -300.0, 10: -150.0, 20: -200.0}
    for n in (5, 10, 20):
        study.enqueue_trial({"n_particles": n})
        trial = study.ask()
        trial.suggest_categorical("n_particles", [5, 10, 20])
        study.tell(trial, values[n])
    pruned = study.ask()
    pruned.suggest_categorical("n_particles", [5, 10, 20])
    study.tell(pruned, state=optuna.trial.TrialState.PRUNED)
    direction, rows = study_rows(storage, "knobs")
    assert direction == "maximize"
    assert [(r["number"], r["state"]) for r in rows] == [(1, "COMPLETE"), (2, "COMPLETE"), (0, "COMPLETE"), (3, "PRUNED")]
    text = study_table(storage, "knobs")
    assert "best: trial 1, value -150: n_particles=10" in text
    assert "4 trials (3 complete, 1 pruned)" in text
    assert text.index("| 1 | complete | -150 | 10 |") < text.index("| 0 | complete | -300 | 5 |")
    out = tmp_path / "study.md"
    main(["--storage", storage, "--study-name", "knobs", "--out", str(out)])
    assert out.read_text(encoding="utf-8") == text
    with pytest.raises(SystemExit):
        main(["--storage", storage, "--study-name", "other"])
    with pytest.raises(SystemExit):
        main(["--storage", str(tmp_path / "none.log"), "--study-name", "knobs"])
    with pytest.raises(ValueError, match=r"'other' is not in .* \(its studies: \['knobs'\]\)"):
        study_rows(storage, "other")


def test_enjoy_names_a_truncated_model_as_damaged(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    log_path = tmp_path / "logs" / "ppo" / "Pendulum-v1_1"
    log_path.mkdir(parents=True)
    PPO("PFPNMlpPolicy", "Pendulum-v1", n_steps=64, batch_size=32, device="cpu").save(log_path / "Pendulum-v1.zip")
    whole = (log_path / "Pendulum-v1.zip").read_bytes()
    (log_path / "Pendulum-v1.zip").write_bytes(whole[: len(whole) // 3])
    with pytest.raises(SystemExit, match=r"sb3-pfpn-enjoy: error: .*Pendulum-v1.zip is damaged or truncated"):
        enjoy(["--algo", "ppo", "--env", "Pendulum-v1", "-f", str(tmp_path / "logs"), "--no-render"])
