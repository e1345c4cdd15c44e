"""``python -m sb3_pfpn.zoo.enjoy`` (``sb3-pfpn-enjoy``): rl_zoo3's enjoy script, knowing ``dpg``.

It takes exactly ``python -m rl_zoo3.enjoy``'s arguments. It imports ``sb3_pfpn`` (policy
aliases, the package's envs), adds ``dpg`` to the zoo's algorithm table, checks the algorithm
and the env id, checks the model file it will load (a damaged or truncated zip is named as such,
not SB3's ``No data found in the saved file``), then hands over to ``rl_zoo3.enjoy.enjoy()``. A bare install (no ``zoo`` extra)
gets the install command instead of an ``ImportError``.
"""

from __future__ import annotations

import argparse
import sys

from sb3_pfpn.zoo import add_dpg_to_zoo, require_zoo_extra

__all__ = ["check_model_file", "enjoy"]


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo", type=str)
    parser.add_argument("--env", type=str, default="CartPole-v1")
    parser.add_argument("--gym-packages", type=str, nargs="+", default=[])
    parser.add_argument("-f", "--folder", type=str, default="rl-trained-agents")
    parser.add_argument("--exp-id", type=int, default=0)
    parser.add_argument("--load-best", action="store_true", default=False)
    parser.add_argument("--load-checkpoint", type=str, default=None)
    parser.add_argument("--load-last-checkpoint", action="store_true", default=False)
    return parser.parse_known_args(argv)[0]


def check_model_file(args: argparse.Namespace) -> None:
    """Check the zip the zoo is about to load (:func:`~sb3_pfpn.common.checks.check_saved_model`).

    The path is found as ``rl_zoo3.enjoy`` finds it; when that fails the zoo says why itself.

    :raises ValueError: a damaged, truncated or member-less zip, or one of another algorithm
    """
    from rl_zoo3 import ALGOS
    from rl_zoo3.utils import EnvironmentName, get_model_path

    from sb3_pfpn.common.checks import check_saved_model

    try:
        _, model_path, _ = get_model_path(
            args.exp_id,
            args.folder,
            args.algo,
            EnvironmentName(args.env),
            args.load_best,
            args.load_checkpoint,
            args.load_last_checkpoint,
        )
    except (AssertionError, ValueError, OSError):
        return  # no model there: rl_zoo3.enjoy reports it (or downloads a pretrained agent)
    check_saved_model(model_path, ALGOS.get(args.algo))


def enjoy(argv: list[str] | None = None) -> None:
    """Check the algorithm and env id, then run ``rl_zoo3.enjoy.enjoy()`` on the same arguments.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    require_zoo_extra("sb3-pfpn-enjoy")
    from sb3_pfpn.zoo.checks import call_with_argv, check_algo, check_env_id
    from sb3_pfpn.zoo.train import import_gym_packages

    add_dpg_to_zoo()
    if not {"-h", "--help"} & set(argv):
        args = _parse(argv)
        try:
            check_algo(args.algo)
            import_gym_packages(args.gym_packages)
            check_env_id(args.env)
            check_model_file(args)
        except ValueError as error:
            raise SystemExit(f"sb3-pfpn-enjoy: error: {error}") from None
    from rl_zoo3.enjoy import enjoy as zoo_enjoy

    call_with_argv(zoo_enjoy, argv)


if __name__ == "__main__":
    enjoy()
