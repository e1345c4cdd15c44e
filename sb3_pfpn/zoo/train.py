"""``python -m sb3_pfpn.zoo.train`` (``sb3-pfpn-train``): rl_zoo3's train script, knowing ``dpg``, checked first.

It takes exactly ``python -m rl_zoo3.train``'s arguments. Before handing over to
``rl_zoo3.train.train()`` it imports ``sb3_pfpn`` (policy aliases, the package's envs: no
``--gym-packages sb3_pfpn`` needed), adds ``dpg`` to the zoo's tables, imports the
``--gym-packages``, reads the hyperparameter entry as the zoo will and refuses bad input with
a clear message (:func:`~sb3_pfpn.zoo.checks.check_hyperparams`), and makes ``-optimize``
search the PFPN knobs when the entry's policy is a PFPN policy.

One argument is its own: ``--pfpn-params NAME [NAME ...]`` (with ``-optimize``) searches only
the named PFPN knobs (``n_particles``, ``resample_interval``, ``resample_threshold_scale``,
``temperature``) and keeps every other hyperparameter as the YAML entry writes it; it is taken
out of the arguments before the zoo parses them.

``--conf-file ppo.yml`` (a bare file name, or ``zoo_hyperparams/ppo.yml`` outside a source
checkout) reads the YAML shipped inside the package; with no ``--conf-file`` the package's
``<algo>.yml`` is used when it has an entry for the env (else the zoo's own file, as usual).
A bare install (no ``zoo`` extra) gets the install command instead of an ``ImportError``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from typing import Any

from sb3_pfpn.zoo import add_dpg_to_zoo, require_zoo_extra

__all__ = [
    "import_gym_packages",
    "parse_zoo_train_args",
    "prepare_zoo_train",
    "split_pfpn_params",
    "train",
    "with_conf_file",
]

_CONF_FLAGS = ("-conf", "--conf-file")


def parse_zoo_train_args(argv: list[str]) -> argparse.Namespace:
    """The zoo train arguments the checks need, parsed as ``rl_zoo3.train`` parses them; others are left alone.

    :param argv: the command-line arguments (without the program name)
    :return: ``algo``, ``env``, ``conf_file``, ``gym_packages``, ``hyperparams`` and ``optimize_hyperparameters``
    """
    from rl_zoo3.utils import StoreDict

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo", type=str)
    parser.add_argument("--env", type=str, default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", type=str, default=None)
    parser.add_argument("--gym-packages", type=str, nargs="+", default=[])
    parser.add_argument("-params", "--hyperparams", type=str, nargs="+", action=StoreDict)
    parser.add_argument("-optimize", "--optimize-hyperparameters", action="store_true", default=False)
    return parser.parse_known_args(argv)[0]


def split_pfpn_params(argv: list[str]) -> tuple[list[str] | None, list[str]]:
    """Take the package's own ``--pfpn-params`` out of the zoo's arguments.

    :param argv: the command-line arguments (without the program name)
    :return: the names given (None without the flag) and the remaining arguments
    :raises ValueError: for ``--pfpn-params`` without a name
    """
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--pfpn-params", type=str, nargs="*", default=None)
    args, rest = parser.parse_known_args(argv)
    if args.pfpn_params is not None and not args.pfpn_params:
        raise ValueError("--pfpn-params needs at least one knob name, e.g. --pfpn-params n_particles temperature")
    return args.pfpn_params, rest


def import_gym_packages(packages: list[str]) -> None:
    """Import the ``--gym-packages`` (and the zoo's own env registrations) as the zoo does.

    :param packages: module names
    """
    import rl_zoo3.import_envs  # noqa: F401  (PyBullet and the zoo's NoVel envs)

    for name in packages:
        try:
            importlib.import_module(name)
        except ImportError as error:
            raise ValueError(f"Cannot import --gym-packages {name!r}: {error}. Install it or fix the name.") from error


def with_conf_file(argv: list[str]) -> list[str]:
    """``argv`` with its ``--conf-file`` resolved by :func:`~sb3_pfpn.zoo.checks.resolve_conf_file`.

    :param argv: the command-line arguments (without the program name)
    :return: the same arguments, the ``--conf-file`` value replaced (or added) when the
        package's own YAML is meant
    """
    from sb3_pfpn.zoo.checks import resolve_conf_file

    args = parse_zoo_train_args(argv)
    resolved = resolve_conf_file(args.algo, args.env, args.conf_file)
    if resolved == args.conf_file:
        return list(argv)
    if args.conf_file is None:
        print(f"sb3-pfpn-train: --conf-file {resolved} (sb3-pfpn's hyperparameters for {args.env})", file=sys.stderr)
        return [*argv, "--conf-file", str(resolved)]
    out = list(argv)
    for i, token in enumerate(out):
        if token in _CONF_FLAGS and i + 1 < len(out) and out[i + 1] == args.conf_file:
            out[i + 1] = str(resolved)
        elif token.split("=", 1)[0] in _CONF_FLAGS and token.split("=", 1)[-1] == args.conf_file:
            out[i] = f"{token.split('=', 1)[0]}={resolved}"
    return out


def prepare_zoo_train(argv: list[str], pfpn_params: list[str] | None = None) -> dict[str, Any]:
    """Everything the package adds before the zoo trains: tables, env packages, checks, PFPN search.

    :param argv: the zoo's command-line arguments (without the program name)
    :param pfpn_params: ``--pfpn-params``: search only these PFPN knobs (needs ``-optimize``)
    :return: the hyperparameter entry as read from the YAML (overrides applied)
    :raises ValueError: on bad input, before anything is created
    """
    from sb3_pfpn.zoo.checks import (
        check_algo,
        check_env_id,
        check_hyperparams,
        eval_policy_kwargs,
        load_hyperparams,
        resolve_policy,
    )
    from sb3_pfpn.zoo.optimize import add_pfpn_search, check_study_args, parse_pfpn_params

    add_dpg_to_zoo()
    args = parse_zoo_train_args(argv)
    algo_class = check_algo(args.algo)
    import_gym_packages(args.gym_packages)
    check_env_id(args.env)
    hyperparams = load_hyperparams(args.algo, args.env, args.conf_file, args.hyperparams)
    check_hyperparams(hyperparams, args.algo, args.env)
    check_study_args(argv)  # --storage, --study-name, --trial-id
    if args.optimize_hyperparameters:
        from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

        if importlib.util.find_spec("pandas") is None:  # rl_zoo3 writes its -optimize report with pandas
            raise ValueError("-optimize writes its report with pandas, which is not installed: pip install 'sb3-pfpn[zoo]'")
        if args.algo not in HYPERPARAMS_SAMPLER:
            samplers = ", ".join(sorted(HYPERPARAMS_SAMPLER))
            raise ValueError(f"rl_zoo3 has no hyperparameter sampler for {args.algo!r} (samplers: {samplers}).")
    policy_class = resolve_policy(hyperparams["policy"], algo_class)
    pfpn_only = None
    if pfpn_params is not None:
        if not args.optimize_hyperparameters:
            raise ValueError("--pfpn-params chooses what -optimize searches: add -optimize, or drop --pfpn-params")
        pfpn_only = parse_pfpn_params(pfpn_params, policy_class)
    add_pfpn_search(args.algo, policy_class, eval_policy_kwargs(hyperparams.get("policy_kwargs")), pfpn_only)
    return hyperparams


def train(argv: list[str] | None = None) -> None:
    """Check the run, then run ``rl_zoo3.train.train()`` on the same arguments.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    require_zoo_extra("sb3-pfpn-train")
    from sb3_pfpn.zoo.checks import call_with_argv

    add_dpg_to_zoo()  # also for --help, which lists the algorithms
    if not {"-h", "--help"} & set(argv):
        try:
            pfpn_params, argv = split_pfpn_params(argv)
            argv = with_conf_file(argv)
            prepare_zoo_train(argv, pfpn_params)
        except ValueError as error:
            raise SystemExit(f"sb3-pfpn-train: error: {error}") from None
    from rl_zoo3.train import train as zoo_train

    call_with_argv(zoo_train, argv)


if __name__ == "__main__":
    train()
