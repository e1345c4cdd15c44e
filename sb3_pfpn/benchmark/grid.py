"""The benchmark's settings and jobs.

Every policy family of one algorithm trains with the same hyperparameters; only the policy
alias and its own knobs (``n_particles`` for PFPN, ``n_bins`` for DISCRETE) differ. The
settings are the PFPN reference's for the Bullet tasks (docs/guide/benchmark.md, 'The settings'): separate actor and
critic MLPs [256, 256], ReLU, orthogonal init, gamma 0.99, lr 3e-4; PPO with 2048-transition
rollouts, minibatch 128, 10 epochs, clip 0.2, GAE 0.95, advantage normalisation, grad-norm
clip 1.0; SAC with batch 256, buffer 1e6, one gradient step per env step. Observations and
(on-policy) rewards are normalised with ``VecNormalize``, as rl-baselines3-zoo does for the
Bullet tasks.

Deviation (the ``"benchmark"`` protocol, the default): PPO collects its 2048 transitions as
8 envs x 256 steps, not 1 env x 2048 steps. On the 2-core machine that is about twice the
throughput (603 vs 323 steps/s measured side by side with PFPN on HalfCheetahBulletEnv-v0); GAE
then sees 256-step segments. The ``"paper"`` protocol (:data:`PROTOCOLS`) is the reference's own:
one env, 2048-step rollouts and no observation or reward normalisation.
"""

from __future__ import annotations

import hashlib
import json
import shlex
import sys
from dataclasses import asdict, dataclass, field
from itertools import product
from typing import Any

from sb3_pfpn.common.options import ON_POLICY_LOGITS_GAIN
from sb3_pfpn.train import PPO_REFERENCE_KWARGS

__all__ = ["ALGO_SETTINGS", "ENV_WRAPPED_FAMILIES", "POLICY_FAMILIES", "PROTOCOLS", "Job", "expand_grid"]

_NET = {"net_arch": {"pi": [256, 256], "vf": [256, 256]}, "activation_fn": "relu", "ortho_init": True}

#: algorithm -> (hyperparameters, policy kwargs shared by every family, n_envs, VecNormalize kwargs or None).
ALGO_SETTINGS: dict[str, dict[str, Any]] = {
    "ppo": {
        # n_steps 256 x 8 envs = the reference's 2048 transitions per rollout
        "hyperparams": {**PPO_REFERENCE_KWARGS, "n_steps": 256, "normalize_advantage": True},
        "policy_kwargs": _NET,
        "n_envs": 8,
        "normalize": {"norm_obs": True, "norm_reward": True, "gamma": 0.99},
    },
    "a2c": {
        "hyperparams": {"n_steps": 5, "learning_rate": 3e-4, "gamma": 0.99, "gae_lambda": 0.95, "max_grad_norm": 1.0},
        "policy_kwargs": _NET,
        "n_envs": 8,
        "normalize": {"norm_obs": True, "norm_reward": True, "gamma": 0.99},
    },
    "sac": {
        "hyperparams": {
            "batch_size": 256,
            "buffer_size": 1_000_000,
            "learning_rate": 3e-4,
            "gamma": 0.99,
            "train_freq": 1,
            "gradient_steps": 1,
            "learning_starts": 10_000,
        },
        "policy_kwargs": {"net_arch": [256, 256], "activation_fn": "relu"},
        "n_envs": 1,
        "normalize": {"norm_obs": True, "norm_reward": False},
    },
}

#: protocol -> algorithm -> what replaces ``ALGO_SETTINGS`` (``hyperparams`` entries are merged).
#: ``"benchmark"`` is the settings above; ``"paper"`` is the PFPN reference's Bullet protocol exactly:
#: one env, PPO's 2048-step rollouts from it, no ``VecNormalize``.
PROTOCOLS: dict[str, dict[str, dict[str, Any]]] = {
    "benchmark": {"ppo": {}, "a2c": {}, "sac": {}},
    "paper": {
        "ppo": {"hyperparams": {"n_steps": 2048}, "n_envs": 1, "normalize": None},
        "sac": {"normalize": None},
    },
}

#: family -> (SB3 policy alias, the algorithms it runs with, the family's own knob or None).
#: ``multicategorical`` is SB3's own ``MlpPolicy`` on the env seen through
#: :class:`~sb3_pfpn.envs.binned.BinnedActions` (``MultiDiscrete`` indices of DISCRETE's bins):
#: SB3's ``MultiCategoricalDistribution``, the stock reference point for DISCRETE.
POLICY_FAMILIES: dict[str, tuple[str, tuple[str, ...], str | None]] = {
    "gaussian": ("MlpPolicy", ("ppo", "a2c", "sac"), None),
    "discrete": ("DiscretizedMlpPolicy", ("ppo", "a2c"), "n_bins"),
    "multicategorical": ("MlpPolicy", ("ppo", "a2c"), "n_bins"),
    "pfpn": ("PFPNMlpPolicy", ("ppo", "a2c", "sac"), "n_particles"),
}
#: Families whose knob sets the env's action wrapper (recorded as the settings' ``action_bins``), not the policy.
ENV_WRAPPED_FAMILIES = frozenset({"multicategorical"})


@dataclass(frozen=True)
class Job:
    """One training run of the grid.

    :param algo: ``ppo``, ``a2c`` or ``sac`` (a key of ``ALGO_SETTINGS``)
    :param family: ``gaussian``, ``discrete`` or ``pfpn`` (a key of ``POLICY_FAMILIES``)
    :param env_id: gymnasium env id
    :param seed: training seed (the eval env uses ``seed + 10_000``)
    :param timesteps: training env steps
    :param eval_freq: env steps between evaluations
    :param eval_episodes: episodes per evaluation
    :param n_particles: PFPN particles per action dimension
    :param n_bins: DISCRETE bins per action dimension
    :param policy_kwargs: further policy kwargs of this job (an ablation: ``{"logits_gain": 1.0}``);
        they enter the label, the settings and the key
    :param eval_stochastic: also evaluate the stochastic policy at every eval point (enters the
        settings and key only when set, so the keys of earlier records stay valid)
    :param protocol: a key of :data:`PROTOCOLS`: ``"benchmark"`` (the default: 8 PPO envs and
        ``VecNormalize``) or ``"paper"`` (the reference's: one env, no normalisation); enters the
        settings and key only when not the default
    :param hyperparams: algorithm hyperparameters of this job over the algorithm's settings (a
        study: ``{"ent_coef": 0.01}``); they enter the label, the settings and the key when given
    """

    algo: str
    family: str
    env_id: str
    seed: int
    timesteps: int
    eval_freq: int = 20_000
    eval_episodes: int = 10
    n_particles: int = 10
    n_bins: int = 11
    policy_kwargs: dict[str, Any] = field(default_factory=dict, hash=False)
    eval_stochastic: bool = False
    protocol: str = "benchmark"
    hyperparams: dict[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        if self.algo not in ALGO_SETTINGS:
            raise ValueError(f"unknown algo {self.algo!r}; the benchmark knows {sorted(ALGO_SETTINGS)}")
        if self.family not in POLICY_FAMILIES:
            raise ValueError(f"unknown policy family {self.family!r}; choose from {sorted(POLICY_FAMILIES)}")
        if self.algo not in POLICY_FAMILIES[self.family][1]:
            raise ValueError(
                f"policy family {self.family!r} does not run with {self.algo!r} "
                f"(it runs with {list(POLICY_FAMILIES[self.family][1])})"
            )
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {self.protocol!r}; choose from {sorted(PROTOCOLS)}")
        if self.algo not in PROTOCOLS[self.protocol]:
            raise ValueError(
                f"the {self.protocol!r} protocol has no settings for {self.algo!r} "
                f"(it has {sorted(PROTOCOLS[self.protocol])}); use protocol 'benchmark'"
            )
        if not isinstance(self.eval_stochastic, bool):
            raise ValueError(f"eval_stochastic must be True or False, got {self.eval_stochastic!r}")
        for name in ("policy_kwargs", "hyperparams"):
            value = getattr(self, name)
            if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
                raise ValueError(f"{name} must be a dict with string keys, got {value!r}")
        for name in ("seed", "timesteps", "eval_freq", "eval_episodes", "n_particles", "n_bins"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (0 if name == "seed" else 1):
                raise ValueError(f"{name} must be a {'non-negative' if name == 'seed' else 'positive'} integer, got {value!r}")

    @property
    def policy(self) -> str:
        """The SB3 policy alias."""
        return POLICY_FAMILIES[self.family][0]

    @property
    def label(self) -> str:
        """The family with its knob: ``gaussian``, ``discrete11``, ``pfpn10``."""
        knob = POLICY_FAMILIES[self.family][2]
        label = self.family + (str(getattr(self, knob)) if knob else "")
        changed = {**self.policy_kwargs, **self.hyperparams}
        if changed:
            label += "[" + ",".join(f"{k}={v}" for k, v in sorted(changed.items())) + "]"
        return label

    def settings(self) -> dict[str, Any]:
        """Everything that determines the run apart from the seed (recorded with the result)."""
        override = PROTOCOLS[self.protocol][self.algo]
        algo = {**ALGO_SETTINGS[self.algo], **override}
        algo["hyperparams"] = {
            **ALGO_SETTINGS[self.algo]["hyperparams"],
            **override.get("hyperparams", {}),
            **self.hyperparams,
        }
        policy_kwargs = dict(algo["policy_kwargs"])
        knob = POLICY_FAMILIES[self.family][2]
        if knob and self.family not in ENV_WRAPPED_FAMILIES:
            policy_kwargs[knob] = getattr(self, knob)
        policy_kwargs.update(self.policy_kwargs)
        if self.family == "pfpn" and self.algo in ("ppo", "a2c"):
            # the effective gain enters the settings (and so the key): a change of the default
            # makes new records, and records without it ran with the 0.1 default (report.display_label)
            policy_kwargs.setdefault("logits_gain", ON_POLICY_LOGITS_GAIN)
        settings = {
            "algo": self.algo,
            "policy": self.policy,
            "policy_kwargs": policy_kwargs,
            "hyperparams": algo["hyperparams"],
            "n_envs": algo["n_envs"],
            "normalize": algo["normalize"],
            "timesteps": self.timesteps,
            "eval_freq": self.eval_freq,
            "eval_episodes": self.eval_episodes,
        }
        if self.family in ENV_WRAPPED_FAMILIES:
            settings["action_bins"] = getattr(self, knob)  # type: ignore[arg-type]
        if self.eval_stochastic:
            settings["eval_stochastic"] = True
        if self.protocol != "benchmark":
            settings["protocol"] = self.protocol
        return settings

    @property
    def key(self) -> str:
        """Identifies the job in the results file: label, env, seed and a hash of :meth:`settings`."""
        digest = hashlib.sha1(json.dumps(self.settings(), sort_keys=True).encode()).hexdigest()[:10]
        return f"{self.algo}/{self.label}/{self.env_id}/seed{self.seed}/{digest}"

    def command(self, results: str, python: str | None = None, **options: str | None) -> list[str]:
        """The command line that runs this job alone (for any scheduler).

        :param results: the results file to append to
        :param python: interpreter (default: this one)
        :param options: further ``--name value`` flags of the ``job`` command (``save_dir``, ``tensorboard``)
        :return: argv
        """
        argv = [python or sys.executable, "-m", "sb3_pfpn.benchmark", "job", "--algo", self.algo, "--policy", self.family]
        argv += ["--env", self.env_id, "--seed", str(self.seed), "--timesteps", str(self.timesteps)]
        argv += ["--eval-freq", str(self.eval_freq), "--eval-episodes", str(self.eval_episodes)]
        argv += ["--n-particles", str(self.n_particles), "--n-bins", str(self.n_bins), "--results", results]
        if self.policy_kwargs:
            argv += ["--policy-kwargs", json.dumps(self.policy_kwargs, sort_keys=True)]
        if self.hyperparams:
            argv += ["--hyperparams", json.dumps(self.hyperparams, sort_keys=True)]
        if self.eval_stochastic:
            argv += ["--eval-stochastic"]
        if self.protocol != "benchmark":
            argv += ["--protocol", self.protocol]
        for name, value in options.items():
            if value is not None:
                argv += ["--" + name.replace("_", "-"), str(value)]
        return argv

    def shell(self, results: str, **options: str | None) -> str:
        """:meth:`command` as one shell-quoted line."""
        return shlex.join(self.command(results, **options))

    def to_dict(self) -> dict[str, Any]:
        """The job's fields (JSON-ready)."""
        return asdict(self)


def expand_grid(
    algos: list[str],
    families: list[str],
    env_ids: list[str],
    seeds: list[int],
    timesteps: int,
    **job_kwargs: Any,
) -> list[Job]:
    """Every valid (algo, family, env, seed) combination, seeds outermost so early seeds finish first.

    A family that does not run with an algorithm (DISCRETE with SAC) is left out of that
    algorithm's jobs rather than failing the grid.

    :param algos: algorithms
    :param families: policy families
    :param env_ids: env ids
    :param seeds: seeds
    :param timesteps: training steps per job
    :param job_kwargs: further :class:`Job` fields (``eval_freq``, ``n_particles``, ...)
    :return: the jobs
    """
    for family in families:
        if family not in POLICY_FAMILIES:
            raise ValueError(f"unknown policy family {family!r}; choose from {sorted(POLICY_FAMILIES)}")
    jobs = []
    for seed, algo, env_id, family in product(seeds, algos, env_ids, families):
        if algo in POLICY_FAMILIES[family][1]:
            jobs.append(Job(algo, family, env_id, seed, timesteps, **job_kwargs))
    if not jobs:
        raise ValueError(f"the grid {algos} x {families} is empty: no family runs with these algorithms")
    return jobs
