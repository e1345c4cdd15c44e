"""Pre-training checks of a zoo run: the algorithm, the env id, the YAML entry and its policy kwargs.

rl_zoo3 finds most mistakes only when it builds the model, after creating the envs and
folders, and then reports them as a bare ``TypeError`` or ``KeyError``. These functions read
the YAML entry exactly as ``rl_zoo3.exp_manager.ExperimentManager.read_hyperparameters`` does
and refuse bad input with a ``ValueError`` that names the problem and the fix.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy

from sb3_pfpn.common.discrete import DiscretizedOnPolicyMixin
from sb3_pfpn.common.off_policy import PFPNOffPolicyMixin
from sb3_pfpn.common.options import GAUSSIAN_ONLY_KWARGS, ParticleOptions, split_policy_kwargs
from sb3_pfpn.common.policies import PFPNOnPolicyMixin
from sb3_pfpn.zoo.optimize import is_pfpn_policy

__all__ = [
    "PFPN_KWARGS",
    "ZOO_KEYS",
    "ZOO_PASSED_ARGS",
    "accepted_names",
    "call_with_argv",
    "check_algo",
    "check_env_id",
    "check_hyperparams",
    "default_conf_file",
    "eval_policy_kwargs",
    "is_pfpn_policy",
    "load_hyperparams",
    "packaged_conf_dir",
    "resolve_conf_file",
    "resolve_policy",
]

#: YAML keys the ExperimentManager consumes itself (rl_zoo3 2.9 ``exp_manager.py``); they never
#: reach the algorithm's constructor.
ZOO_KEYS = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "normalize",
        "monitor_kwargs",
        "env_kwargs",
        "frame_stack",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "noise_type",
        "noise_std",
    }
)
#: Constructor arguments the zoo passes itself, with the command-line option that sets each.
ZOO_PASSED_ARGS = {
    "env": "--env",
    "tensorboard_log": "--tensorboard-log",
    "seed": "--seed",
    "verbose": "--verbose",
    "device": "--device",
}
#: Names every PFPN policy understands and no other policy does.
PFPN_KWARGS = frozenset(ParticleOptions.names()) | {"temperature"}
_NOT_KWARGS = frozenset({"self", "args", "kwargs", "_init_setup_model"})


def _algos() -> dict[str, type[BaseAlgorithm]]:
    from rl_zoo3.utils import ALGOS

    from sb3_pfpn.zoo.tables import add_dpg_to_zoo

    add_dpg_to_zoo()
    return ALGOS


def _hint(name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, sorted(known), n=1)
    return f"{name!r} (did you mean {close[0]!r}?)" if close else repr(name)


def accepted_names(cls: type) -> set[str]:
    """Keyword arguments ``cls(...)`` accepts, following ``**kwargs`` up the MRO.

    :param cls: a class
    :return: the parameter names of its ``__init__`` and of each parent's that ``**kwargs`` reaches
    """
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        parameters = inspect.signature(klass.__init__).parameters.values()  # type: ignore[misc]
        names |= {p.name for p in parameters if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return names - _NOT_KWARGS


def check_algo(algo: str) -> type[BaseAlgorithm]:
    """The algorithm class of a zoo name (``dpg`` included).

    :param algo: the ``--algo`` value
    :return: its class
    """
    algos = _algos()
    if algo not in algos:
        raise ValueError(f"Unknown algorithm {_hint(algo, algos)}. Pass --algo with one of: {', '.join(sorted(algos))}.")
    return algos[algo]


def check_env_id(env_id: str) -> None:
    """Refuse an env id that is not registered (call it after importing the ``--gym-packages``).

    :param env_id: the ``--env`` value
    """
    if env_id in gym.registry:
        return
    close = difflib.get_close_matches(env_id, list(gym.registry), n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise ValueError(
        f"Environment {env_id!r} is not registered with gymnasium.{hint} Pass the module that registers it with "
        "--gym-packages (sb3_pfpn's own and the PyBullet envs are registered already)."
    )


def default_conf_file(algo: str) -> Path:
    """The YAML file rl_zoo3 reads when ``--conf-file`` is not given.

    :param algo: the zoo algorithm name
    :return: ``rl_zoo3/hyperparams/<algo>.yml`` (it may not exist, e.g. for ``dpg``)
    """
    import rl_zoo3

    return Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"


def packaged_conf_dir() -> Path:
    """The folder of the package's own zoo YAML files (``zoo_hyperparams/``).

    An installed wheel has them as ``sb3_pfpn/zoo_hyperparams/``; a source checkout (also an
    editable install) has them at the top of the tree.

    :return: the folder (it exists)
    :raises FileNotFoundError: when neither is there (a broken install)
    """
    package = Path(__file__).resolve().parents[1]
    for folder in (package / "zoo_hyperparams", package.parent / "zoo_hyperparams"):
        if (folder / "ppo.yml").is_file():
            return folder
    raise FileNotFoundError(f"sb3-pfpn's zoo_hyperparams/ is missing from {package}: reinstall sb3-pfpn.")


def _has_entry(conf_file: Path, env_id: str) -> bool:
    entries = _read_conf(str(conf_file))
    from rl_zoo3.exp_manager import ExperimentManager

    if env_id in entries or "default" in entries:
        return True
    # rl_zoo3's is_atari looks the id up in gymnasium's registry: an unregistered id is no Atari game
    return env_id in gym.registry and "atari" in entries and ExperimentManager.is_atari(env_id)


def resolve_conf_file(algo: str, env_id: str, conf_file: str | None) -> str | None:
    """The ``--conf-file`` the zoo should read, finding the package's own YAML files.

    - a path that exists, or a Python module name, is kept;
    - a ``.yml``/``.yaml`` name that does not exist here (``ppo.yml``, ``zoo_hyperparams/ppo.yml``
      outside a source checkout) is looked up by its file name in :func:`packaged_conf_dir`;
    - no ``--conf-file``: the package's ``<algo>.yml`` when it has an entry for ``env_id``, else
      ``None`` (the zoo then reads its own ``hyperparams/<algo>.yml`` as usual).

    :param algo: the zoo algorithm name
    :param env_id: the env id
    :param conf_file: the ``--conf-file`` value, or ``None``
    :return: the value to pass on as ``--conf-file`` (``None``: do not pass one)
    :raises ValueError: for a YAML name found neither here nor in the package
    """
    if conf_file is None:
        packaged = packaged_conf_dir() / f"{algo}.yml"
        return str(packaged) if packaged.is_file() and _has_entry(packaged, env_id) else None
    if not conf_file.endswith((".yml", ".yaml")) or Path(conf_file).is_file():
        return conf_file
    packaged = packaged_conf_dir() / Path(conf_file).name
    if packaged.is_file():
        return str(packaged)
    shipped = ", ".join(sorted(p.name for p in packaged_conf_dir().glob("*.yml")))
    raise ValueError(
        f"Hyperparameter file {conf_file!r} does not exist, and sb3-pfpn ships no {Path(conf_file).name!r} "
        f"(it ships {shipped}). Check the --conf-file path."
    )


def _read_conf(conf_file: str) -> dict[str, Any]:
    """All entries of a zoo config: a YAML file, a Python file or a module with ``hyperparams``."""
    if conf_file.endswith((".yml", ".yaml")):
        if not Path(conf_file).is_file():
            raise ValueError(f"Hyperparameter file {conf_file!r} does not exist; check the --conf-file path.")
        with open(conf_file, encoding="utf-8") as file:
            entries = yaml.safe_load(file)
    elif conf_file.endswith(".py"):
        if not Path(conf_file).is_file():
            raise ValueError(f"Hyperparameter file {conf_file!r} does not exist; check the --conf-file path.")
        namespace: dict[str, Any] = {}
        exec(Path(conf_file).read_text(encoding="utf-8"), namespace)
        entries = namespace.get("hyperparams")
    else:
        entries = getattr(importlib.import_module(conf_file), "hyperparams", None)
    if not isinstance(entries, dict):
        raise ValueError(
            f"{conf_file!r} holds no hyperparameter entries: expected a mapping from env ids to hyperparameters "
            "(a Python config must define a dict named 'hyperparams')."
        )
    return entries


def load_hyperparams(
    algo: str, env_id: str, conf_file: str | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The zoo's hyperparameters for ``env_id``, looked up as rl_zoo3 does.

    The entry keyed by the env id, else ``atari`` for Atari envs, else ``default``; then the
    ``-params`` overrides. Values stay unprocessed (``policy_kwargs`` may be a string).

    :param algo: the zoo algorithm name
    :param env_id: the env id (registered)
    :param conf_file: the ``--conf-file`` value; ``None``: the zoo's own ``hyperparams/<algo>.yml``
    :param overrides: the ``-params`` values
    :return: a copy of the entry, overrides applied
    """
    if conf_file is None:
        path = default_conf_file(algo)
        if not path.is_file():
            raise ValueError(
                f"rl_zoo3 ships no hyperparameters for {algo!r}: pass --conf-file with a zoo YAML that has an entry "
                f"for {env_id!r} (sb3-pfpn-train finds the package's own by name: --conf-file {algo}.yml)."
            )
        conf_file = str(path)
    entries = _read_conf(conf_file)
    from rl_zoo3.exp_manager import ExperimentManager

    if env_id in entries:
        entry = entries[env_id]
    elif ExperimentManager.is_atari(env_id) and "atari" in entries:
        entry = entries["atari"]
    elif "default" in entries:
        entry = entries["default"]
    else:
        raise ValueError(
            f"{conf_file} has no entry for {env_id!r} (entries: {', '.join(map(str, entries)) or 'none'}). "
            f"Add a '{env_id}:' entry (or a 'default:' one), or pass another --conf-file."
        )
    if not isinstance(entry, dict):
        raise ValueError(f"The entry for {env_id!r} in {conf_file} must be a mapping of hyperparameters, got {entry!r}.")
    return {**entry, **(overrides or {})}


def resolve_policy(policy: str | type, algo_class: type[BaseAlgorithm]) -> type[BasePolicy]:
    """The policy class a zoo ``policy:`` value names for ``algo_class``.

    :param policy: an alias of the algorithm (``"PFPNMlpPolicy"``), a dotted path or a class
    :param algo_class: the algorithm
    :return: the policy class
    """
    aliases = algo_class.policy_aliases
    if isinstance(policy, str) and "." not in policy:
        if policy not in aliases:
            raise ValueError(
                f"Unknown policy {_hint(policy, aliases)} for {algo_class.__name__}: use one of "
                f"{', '.join(sorted(aliases))} (the PFPN* aliases need 'import sb3_pfpn'), or a dotted class path."
            )
        return aliases[policy]
    if isinstance(policy, str):
        from rl_zoo3.utils import get_class_by_name

        try:
            cls = get_class_by_name(policy)
        except (ImportError, AttributeError) as error:
            raise ValueError(f"Cannot import the policy class {policy!r}: {error}. Check the dotted path.") from error
    else:
        cls = policy
    families = {k for alias in aliases.values() for k in alias.__mro__ if issubclass(k, BasePolicy) and k is not BasePolicy}
    if not (isinstance(cls, type) and issubclass(cls, BasePolicy)) or not families & set(cls.__mro__):
        raise ValueError(
            f"{policy!r} is not a policy for {algo_class.__name__}: its policies derive from "
            f"{', '.join(sorted({alias.__name__ for alias in aliases.values()}))}."
        )
    return cls


def eval_policy_kwargs(policy_kwargs: str | dict[str, Any] | None) -> dict[str, Any]:
    """``policy_kwargs`` as the zoo sees it: a string is evaluated in ``rl_zoo3.exp_manager``'s namespace.

    :param policy_kwargs: the YAML value (``"dict(n_particles=10, net_arch=[64, 64])"``) or a dict
    :return: the keyword arguments
    """
    if policy_kwargs is None:
        return {}
    if isinstance(policy_kwargs, str):
        import rl_zoo3.exp_manager

        try:
            policy_kwargs = eval(policy_kwargs, dict(vars(rl_zoo3.exp_manager)))
        except Exception as error:
            raise ValueError(f"policy_kwargs {policy_kwargs!r} is not a valid Python expression: {error}") from error
    if not isinstance(policy_kwargs, dict):
        raise ValueError(f'policy_kwargs must be a dict (or a string such as "dict(n_particles=10)"), got {policy_kwargs!r}')
    return dict(policy_kwargs)


def _check_policy_kwargs(policy_class: type[BasePolicy], policy_kwargs: dict[str, Any]) -> None:
    owner = policy_class.__name__
    parent: type[BasePolicy]
    if issubclass(policy_class, PFPNOnPolicyMixin):
        extra: tuple[str, ...] = ("action_range",)
        parent = policy_class.sb3_policy
    elif issubclass(policy_class, PFPNOffPolicyMixin):
        extra = () if policy_class.deterministic_actor else ("temperature",)
        parent = policy_class.sb3_policy
    else:
        misplaced = sorted(PFPN_KWARGS & set(policy_kwargs) - accepted_names(policy_class))
        if misplaced:
            raise ValueError(
                f"policy_kwargs {misplaced} are PFPN knobs, but {owner} is not a PFPN policy. Use a PFPN policy "
                "(policy: 'PFPNMlpPolicy', ...) or drop them."
            )
        known = accepted_names(policy_class) - {"observation_space", "action_space", "lr_schedule"}
        if issubclass(policy_class, DiscretizedOnPolicyMixin):  # its constructor refuses these too
            known -= GAUSSIAN_ONLY_KWARGS | {"use_sde"}
        unknown = [_hint(k, known) for k in policy_kwargs if k not in known]
        if unknown:
            accepted = ", ".join(sorted(known))
            raise ValueError(f"{owner} does not take policy_kwargs {', '.join(unknown)}. Accepted: {accepted}.")
        return
    try:  # the same split (and messages) as the policy's constructor
        split_policy_kwargs(policy_kwargs, parent, owner, extra=extra)
    except (TypeError, ValueError) as error:
        raise ValueError(f"Bad policy_kwargs for {owner}: {error}") from error


def _policy_argument_names() -> set[str]:
    """The knobs of the PFPN and DISCRETE policies (what a YAML may misplace at the top level)."""
    import dataclasses

    from sb3_pfpn.common.options import ParticleOptions

    return {f.name for f in dataclasses.fields(ParticleOptions)} | {"n_bins", "temperature", "action_range"}


def check_hyperparams(hyperparams: dict[str, Any], algo: str, env_id: str) -> None:
    """Refuse a zoo hyperparameter entry that would fail (or silently misbehave) once training starts.

    Checks the algorithm name, that ``env_id`` is registered, that every key is either the
    algorithm's constructor argument or one the zoo consumes (:data:`ZOO_KEYS`), the policy
    name, and the policy kwargs: PFPN knobs through the same validation as the PFPN policies'
    constructors, PFPN knobs given to a non-PFPN policy, unknown names with a close-match hint.

    :param hyperparams: the entry as :func:`load_hyperparams` returns it (unprocessed)
    :param algo: the zoo algorithm name (``ppo``, ``sac``, ``dpg``, ...)
    :param env_id: the env id
    :raises ValueError: naming the problem and the fix
    """
    algo_class = check_algo(algo)
    check_env_id(env_id)
    where = f"The {algo} hyperparameters for {env_id!r}"
    passed = sorted(set(hyperparams) & set(ZOO_PASSED_ARGS))
    if passed:
        options = ", ".join(f"{k} ({ZOO_PASSED_ARGS[k]})" for k in passed)
        raise ValueError(f"{where} set {passed}, which the zoo passes itself: use the command-line options {options}.")
    known = (accepted_names(algo_class) - set(ZOO_PASSED_ARGS)) | ZOO_KEYS
    policy_knobs = sorted(k for k in hyperparams if k not in known and k in _policy_argument_names())
    if policy_knobs:
        example = ", ".join(f"{k}={hyperparams[k]!r}" for k in policy_knobs)
        them = "them" if len(policy_knobs) > 1 else "it"
        raise ValueError(
            f"{where} set {policy_knobs} at the top level, but they are the policy's arguments: move {them} into "
            f'policy_kwargs, e.g. policy_kwargs: "dict({example})"'
        )
    unknown = [_hint(k, known) for k in hyperparams if k not in known]
    if unknown:
        raise ValueError(
            f"{where} have keys {algo_class.__name__} does not take: {', '.join(unknown)}. Remove or rename them "
            f"(zoo keys: {', '.join(sorted(ZOO_KEYS))}; {algo_class.__name__} arguments: "
            f"{', '.join(sorted(known - ZOO_KEYS))})."
        )
    if "policy" not in hyperparams:
        raise ValueError(f"{where} have no 'policy' key: add e.g. policy: 'PFPNMlpPolicy'.")
    if "n_timesteps" not in hyperparams:  # rl_zoo3 2.9 deletes the key even when -n overrides it
        raise ValueError(f"{where} have no 'n_timesteps' key: add one (the zoo needs it even when -n is given).")
    if hyperparams.get("noise_type") is not None and "noise_std" not in hyperparams:
        raise ValueError(f"{where} set noise_type without noise_std: add e.g. noise_std: 0.1.")
    if "noise_std" in hyperparams and hyperparams.get("noise_type") is None:
        raise ValueError(f"{where} set noise_std without noise_type: add noise_type: 'normal' (or 'ornstein-uhlenbeck').")
    for key in ("env_kwargs", "monitor_kwargs"):
        if key in hyperparams and hyperparams[key] is not None and not isinstance(hyperparams[key], dict):
            raise ValueError(
                f"{where} give {key} as {hyperparams[key]!r}: the zoo passes it with ** unevaluated, so it must be a "
                f"YAML mapping, e.g. '{key}:' followed by an indented 'max_episode_steps: 5000'."
            )
    for key in ("alpha_theta", "alpha_w", "alpha_v", "alpha_u"):
        if key in hyperparams and key in accepted_names(algo_class) and isinstance(hyperparams[key], str):
            raise ValueError(
                f"{where} give {key} as the string {hyperparams[key]!r}: the zoo converts only learning_rate "
                "(and clip ranges) from strings; give a number."
            )
    policy_class = resolve_policy(hyperparams["policy"], algo_class)
    _check_policy_kwargs(policy_class, eval_policy_kwargs(hyperparams.get("policy_kwargs")))


def call_with_argv(main: Callable[[], None], argv: list[str]) -> None:
    """Run a zoo script's ``main()`` (which reads ``sys.argv``) on ``argv``, restoring ``sys.argv`` after.

    :param main: ``rl_zoo3.train.train`` or ``rl_zoo3.enjoy.enjoy``
    :param argv: the arguments (without the program name)
    """
    program, sys.argv = sys.argv, [sys.argv[0], *argv]
    try:
        main()
    finally:
        sys.argv = program
