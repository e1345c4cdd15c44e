"""Optuna search spaces for the zoo's ``-optimize``: the PFPN knobs next to the zoo's own, and DPG's step sizes.

rl_zoo3 samples a trial with ``HYPERPARAMS_SAMPLER[algo](trial, n_actions, n_envs, additional_args)``
and turns a stored trial's params back into hyperparameters with ``HYPERPARAMS_CONVERTER[algo]``
(``--trial-id``). :func:`add_pfpn_search` wraps both entries of one algorithm, so the zoo's
own search space is kept and the PFPN knobs are searched alongside it; the zoo's code is not
touched. With ``pfpn_only`` (``sb3-pfpn-train --pfpn-params NAME ...``) only the named PFPN knobs
are searched and every other hyperparameter stays as the YAML entry writes it, so a PFPN run
can be tuned against a fixed, already tuned Gaussian entry. :func:`sample_dpg_params` is the
search space of ``dpg``.

Several processes, on one machine or many, share a study through the zoo's ``--storage``: a
path ending in ``.log`` is an Optuna journal file (one file system), anything else an Optuna RDB
URL (``sqlite:///study.db`` on one machine, ``postgresql://user:password@host/db`` across
machines). :func:`check_study_args` checks ``--storage``, ``--study-name`` and ``--trial-id``
before the zoo starts.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_pfpn.common.off_policy import PFPNOffPolicyMixin
from sb3_pfpn.common.options import GAUSSIAN_ONLY_KWARGS, ParticleOptions
from sb3_pfpn.common.policies import PFPNOnPolicyMixin

__all__ = [
    "ACTOR_STEP_SIZES",
    "CRITIC_STEP_SIZES",
    "N_PARTICLES_GRID",
    "PFPN_PARAMS",
    "RESAMPLE_INTERVAL_GRID",
    "add_pfpn_search",
    "check_study_args",
    "convert_dpg_params",
    "convert_pfpn_params",
    "is_pfpn_policy",
    "open_storage",
    "parse_pfpn_params",
    "pfpn_converter",
    "pfpn_sampler",
    "sample_dpg_params",
    "sample_pfpn_params",
    "searchable_pfpn_params",
]

if TYPE_CHECKING:  # optuna comes with rl_zoo3; importing this module does not need it
    import optuna

Sampler = Callable[["optuna.Trial", int, int, dict], dict[str, Any]]
Converter = Callable[[dict[str, Any]], dict[str, Any]]

#: Particles per action dimension (the reference uses 10 on Bullet tasks, 35 on the DeepMimic ones).
N_PARTICLES_GRID = (5, 10, 20, 35)
#: Acted states between two resamplings (our default is 20,000).
RESAMPLE_INTERVAL_GRID = (2_000, 5_000, 10_000, 20_000, 50_000)
#: The trial params that belong to the PFPN policy (``resample_threshold_scale * 1 / n_particles``
#: is the threshold, which must lie below ``1 / n_particles``; the reference's is 0.05).
PFPN_PARAMS = ("n_particles", "resample_interval", "resample_threshold_scale", "temperature")
#: Log grid of the actor step size ``alpha_theta`` (and ``alpha_u``).
ACTOR_STEP_SIZES = (1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2)
#: Log grid of the critic step sizes ``alpha_w`` and ``alpha_v``.
CRITIC_STEP_SIZES = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1)


def is_pfpn_policy(policy_class: type) -> bool:
    """Whether ``policy_class`` is a PFPN policy (on- or off-policy).

    :param policy_class: a policy class
    :return: whether it takes the PFPN knobs
    """
    return issubclass(policy_class, (PFPNOnPolicyMixin, PFPNOffPolicyMixin))


def _has_temperature(policy_class: type) -> bool:
    return issubclass(policy_class, PFPNOffPolicyMixin) and not policy_class.deterministic_actor


def searchable_pfpn_params(policy_class: type) -> tuple[str, ...]:
    """The PFPN trial params that ``policy_class`` has (``temperature`` only for stochastic off-policy actors).

    :param policy_class: a PFPN policy class
    :return: a subset of ``PFPN_PARAMS``, in its order
    """
    return tuple(name for name in PFPN_PARAMS if name != "temperature" or _has_temperature(policy_class))


def convert_pfpn_params(params: dict[str, Any], n_particles: int | None = None) -> dict[str, Any]:
    """PFPN trial params as ``policy_kwargs`` entries.

    :param params: trial params, a subset of ``PFPN_PARAMS``
    :param n_particles: the particle count the threshold scale refers to when ``params`` has no
        ``n_particles`` (the YAML's, else the package default 10)
    :return: ``n_particles``, ``resample_interval``, ``resample_threshold`` and ``temperature``
        as far as given
    """
    kwargs: dict[str, Any] = {k: params[k] for k in ("n_particles", "resample_interval", "temperature") if k in params}
    if "resample_threshold_scale" in params:
        count = params.get("n_particles", n_particles if n_particles is not None else ParticleOptions.n_particles)
        kwargs["resample_threshold"] = params["resample_threshold_scale"] / count
    return kwargs


def sample_pfpn_params(
    trial: optuna.Trial,
    policy_class: type,
    names: tuple[str, ...] | None = None,
    n_particles: int | None = None,
) -> dict[str, Any]:
    """Sample the PFPN knobs of ``policy_class``.

    :param trial: the Optuna trial
    :param policy_class: a PFPN policy class (``temperature`` only for the SAC/TQC/CrossQ actors)
    :param names: the knobs to search (default: all of :func:`~sb3_pfpn.zoo.optimize.searchable_pfpn_params`)
    :param n_particles: the YAML's particle count, for the threshold when ``n_particles`` is not searched
    :return: the knobs as ``policy_kwargs`` entries
    """
    names = searchable_pfpn_params(policy_class) if names is None else names
    spaces: dict[str, Callable[[], Any]] = {
        "n_particles": lambda: trial.suggest_categorical("n_particles", N_PARTICLES_GRID),
        "resample_interval": lambda: trial.suggest_categorical("resample_interval", RESAMPLE_INTERVAL_GRID),
        "resample_threshold_scale": lambda: trial.suggest_float("resample_threshold_scale", 0.01, 0.5, log=True),
        "temperature": lambda: trial.suggest_float("temperature", 0.1, 2.0, log=True),
    }
    params = {name: spaces[name]() for name in PFPN_PARAMS if name in names}
    kwargs = convert_pfpn_params(params, n_particles)
    if "resample_threshold" in kwargs:
        trial.set_user_attr("resample_threshold", kwargs["resample_threshold"])
    return kwargs


def parse_pfpn_params(names: list[str], policy_class: type) -> tuple[str, ...]:
    """Check the ``--pfpn-params`` names against the knobs ``policy_class`` has.

    :param names: the names given
    :param policy_class: the run's policy class
    :return: the names, in ``PFPN_PARAMS`` order
    :raises ValueError: for a policy that is not a PFPN policy, an unknown or repeated name
    """
    if not is_pfpn_policy(policy_class):
        raise ValueError(
            f"--pfpn-params searches PFPN knobs, but the entry's policy {policy_class.__name__} is not a PFPN "
            "policy; drop --pfpn-params (the zoo's own search space is used) or use a PFPN* policy"
        )
    allowed = searchable_pfpn_params(policy_class)
    unknown = [name for name in names if name not in allowed]
    if unknown:
        raise ValueError(f"--pfpn-params: {unknown} not searchable for {policy_class.__name__}; choose from {list(allowed)}")
    if len(set(names)) != len(names) or not names:
        raise ValueError(f"--pfpn-params needs distinct names out of {list(allowed)}, got {names}")
    return tuple(name for name in allowed if name in names)


def _merge(hyperparams: dict[str, Any], pfpn_kwargs: dict[str, Any], base_policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The zoo's sampled hyperparameters with the PFPN knobs in ``policy_kwargs``.

    ``policy_kwargs`` is the YAML's (so ``action_range`` and the like survive), updated with the
    zoo's sampled entries and the PFPN knobs; Gaussian-only entries are dropped.
    """
    policy_kwargs = {**base_policy_kwargs, **(hyperparams.get("policy_kwargs") or {}), **pfpn_kwargs}
    for key in GAUSSIAN_ONLY_KWARGS:
        policy_kwargs.pop(key, None)
    return {**hyperparams, "policy_kwargs": policy_kwargs}


def pfpn_sampler(
    zoo_sampler: Sampler,
    policy_class: type,
    base_policy_kwargs: dict[str, Any] | None = None,
    pfpn_only: tuple[str, ...] | None = None,
) -> Sampler:
    """The zoo's sampler with the PFPN knobs added.

    :param zoo_sampler: an rl_zoo3 sampler, e.g. ``sample_ppo_params``
    :param policy_class: the PFPN policy class of the run
    :param base_policy_kwargs: the YAML's ``policy_kwargs`` (evaluated)
    :param pfpn_only: search only these PFPN knobs (the zoo's sampler is not called: every other
        hyperparameter stays the YAML's); None searches the zoo's space and every PFPN knob
    :return: a sampler with the zoo's signature
    """
    base = dict(base_policy_kwargs or {})
    n_particles = base.get("n_particles")

    def sampler(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        hyperparams = {} if pfpn_only else zoo_sampler(trial, n_actions, n_envs, additional_args)
        return _merge(hyperparams, sample_pfpn_params(trial, policy_class, pfpn_only, n_particles), base)

    sampler.zoo_function = zoo_sampler  # type: ignore[attr-defined]
    return sampler


def pfpn_converter(
    zoo_converter: Converter, policy_class: type, base_policy_kwargs: dict[str, Any] | None = None
) -> Converter:
    """The zoo's converter of stored trial params, PFPN params going to ``policy_kwargs``.

    :param zoo_converter: an rl_zoo3 converter, e.g. ``convert_onpolicy_params``
    :param policy_class: the PFPN policy class of the run
    :param base_policy_kwargs: the YAML's ``policy_kwargs`` (evaluated)
    :return: a converter with the zoo's signature
    """
    base = dict(base_policy_kwargs or {})
    del policy_class  # the params say which knobs were searched

    def converter(params: dict[str, Any]) -> dict[str, Any]:
        rest = {k: v for k, v in params.items() if k not in PFPN_PARAMS}
        pfpn = {k: v for k, v in params.items() if k in PFPN_PARAMS}
        # a --pfpn-params study stored PFPN knobs only: the YAML's hyperparameters stay
        return _merge(zoo_converter(rest) if rest else {}, convert_pfpn_params(pfpn, base.get("n_particles")), base)

    converter.zoo_function = zoo_converter  # type: ignore[attr-defined]
    return converter


def add_pfpn_search(
    algo: str,
    policy_class: type,
    base_policy_kwargs: dict[str, Any] | None = None,
    pfpn_only: tuple[str, ...] | None = None,
) -> bool:
    """Make ``-optimize`` (and ``--trial-id``) of ``algo`` search the PFPN knobs of ``policy_class``.

    Wraps ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER[algo]`` and ``HYPERPARAMS_CONVERTER[algo]``
    (again on a second call, never twice). A non-PFPN policy leaves the zoo's entries as they are.

    :param algo: the zoo algorithm name
    :param policy_class: the run's policy class
    :param base_policy_kwargs: the YAML's ``policy_kwargs`` (evaluated), kept under the sampled ones
    :param pfpn_only: search only these PFPN knobs and keep the YAML's other hyperparameters
        (checked with :func:`~sb3_pfpn.zoo.optimize.parse_pfpn_params`); None: the zoo's space and every PFPN knob
    :return: whether the entries now search the PFPN knobs
    """
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    if algo not in HYPERPARAMS_SAMPLER:
        return False
    zoo_sampler = getattr(HYPERPARAMS_SAMPLER[algo], "zoo_function", HYPERPARAMS_SAMPLER[algo])
    zoo_converter = getattr(HYPERPARAMS_CONVERTER[algo], "zoo_function", HYPERPARAMS_CONVERTER[algo])
    if not is_pfpn_policy(policy_class):
        HYPERPARAMS_SAMPLER[algo], HYPERPARAMS_CONVERTER[algo] = zoo_sampler, zoo_converter
        return False
    # the wrappers take the zoo's arguments; its tables are typed with the parameter names of its functions
    HYPERPARAMS_SAMPLER[algo] = pfpn_sampler(zoo_sampler, policy_class, base_policy_kwargs, pfpn_only)  # type: ignore[assignment]
    HYPERPARAMS_CONVERTER[algo] = pfpn_converter(zoo_converter, policy_class, base_policy_kwargs)  # type: ignore[assignment]
    return True


def sample_dpg_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sampler for DPG: the four step sizes on log grids and the natural actor step.

    :param trial: the Optuna trial
    :param n_actions: action dimension (unused, the zoo's signature)
    :param n_envs: number of envs (unused, the zoo's signature)
    :param additional_args: the zoo's extra arguments (unused)
    :return: DPG hyperparameters
    """
    return convert_dpg_params(
        {
            "alpha_theta": trial.suggest_categorical("alpha_theta", ACTOR_STEP_SIZES),
            "alpha_w": trial.suggest_categorical("alpha_w", CRITIC_STEP_SIZES),
            "alpha_v": trial.suggest_categorical("alpha_v", CRITIC_STEP_SIZES),
            "alpha_u": trial.suggest_categorical("alpha_u", ACTOR_STEP_SIZES),
            "natural": trial.suggest_categorical("natural", [False, True]),
        }
    )


def convert_dpg_params(params: dict[str, Any]) -> dict[str, Any]:
    """DPG trial params as hyperparameters (they are DPG's own argument names).

    :param params: the trial params
    :return: a copy
    """
    return dict(params)


def open_storage(storage: str) -> Any:
    """The Optuna storage the zoo makes of ``--storage``: a journal file for ``*.log``, else an RDB URL.

    A SQLite file's folder is created, as the zoo creates a journal file's.

    :param storage: the ``--storage`` value
    :return: an ``optuna.storages.BaseStorage``
    :raises ValueError: for a value that is neither, or an RDB whose driver is not installed
    """
    import optuna
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    if storage.endswith(".log"):
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(storage))
    hint = "use a journal file (a path ending in .log) or an RDB URL such as sqlite:///study.db or postgresql://user:password@host/db"
    try:
        url = make_url(storage)
        url.get_dialect()
    except ArgumentError:
        raise ValueError(f"--storage {storage!r} is neither a journal file nor a database URL; {hint}") from None
    except (NoSuchModuleError, ImportError) as error:
        raise ValueError(
            f"--storage {storage!r}: the database driver is not installed ({error}); "
            "for PostgreSQL: pip install psycopg2-binary"
        ) from None
    if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:"):
        Path(url.database).parent.mkdir(parents=True, exist_ok=True)
    try:
        return optuna.storages.RDBStorage(storage)
    except Exception as error:  # a missing driver module, or a server that cannot be reached
        hint = " (for PostgreSQL: pip install psycopg2-binary)" if url.get_backend_name() == "postgresql" else ""
        raise ValueError(f"--storage {storage!r} cannot be opened: {str(error).splitlines()[0]}{hint}") from None


def check_study_args(argv: list[str]) -> None:
    """Check the zoo's ``--storage``, ``--study-name`` and ``--trial-id`` before it starts.

    ``--trial-id`` must name a trial of the study (rl_zoo3 indexes ``study.trials`` and would stop
    with a bare ``IndexError``) and cannot be 0 (rl_zoo3 tests the id for truth and would train
    with the YAML's hyperparameters instead); it needs ``--storage`` and ``--study-name``.

    :param argv: the command-line arguments of the zoo's train script
    :raises ValueError: naming the problem and the fix
    """
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--storage", type=str, default=None)
    parser.add_argument("--study-name", type=str, default=None)
    parser.add_argument("--trial-id", type=int, default=None)
    args = parser.parse_known_args(argv)[0]
    if args.trial_id is None:
        if args.storage is not None:
            open_storage(args.storage)
        return
    if args.storage is None or args.study_name is None:
        raise ValueError("--trial-id needs the --storage and --study-name of the study that holds the trial")
    if args.trial_id == 0:
        raise ValueError(
            "--trial-id 0 would be ignored: rl_zoo3 loads a trial only for a non-zero id; "
            "pass trial 0's hyperparameters with -params instead"
        )
    import optuna

    try:
        study = optuna.load_study(study_name=args.study_name, storage=open_storage(args.storage))
    except KeyError:
        names = optuna.get_all_study_names(storage=open_storage(args.storage))
        raise ValueError(f"--study-name {args.study_name!r} is not in {args.storage} (its studies: {names})") from None
    n_trials = len(study.trials)
    if not 0 <= args.trial_id < n_trials:
        ids = f"ids 0 to {n_trials - 1}" if n_trials else "no trials yet"
        raise ValueError(
            f"--trial-id {args.trial_id}: study {args.study_name!r} in {args.storage} has {n_trials} trials ({ids})"
        )
