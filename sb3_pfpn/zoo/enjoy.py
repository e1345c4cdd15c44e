"""``python -m sb3_pfpn.zoo.enjoy`` (``sb3-pfpn-enjoy``): rl_zoo3's enjoy script, knowing ``dpg``.

It takes exactly ``python -m rl_zoo3.enjoy``'s arguments. It imports ``sb3_pfpn`` (policy
aliases, the package's envs), adds ``dpg`` to the zoo's algorithm table, checks the algorithm
and the env id, then hands over to ``rl_zoo3.enjoy.enjoy()``. A bare install (no ``zoo`` extra)
gets the install command instead of an ``ImportError``.
"""

from __future__ import annotations

import argparse
import sys

from sb3_pfpn.zoo import add_dpg_to_zoo, require_zoo_extra

__all__ = ["enjoy"]


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo", type=str)
    parser.add_argument("--env", type=str, default="CartPole-v1")
    parser.add_argument("--gym-packages", type=str, nargs="+", default=[])
    return parser.parse_known_args(argv)[0]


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
        except ValueError as error:
            raise SystemExit(f"sb3-pfpn-enjoy: error: {error}") from None
    from rl_zoo3.enjoy import enjoy as zoo_enjoy

    call_with_argv(zoo_enjoy, argv)


if __name__ == "__main__":
    enjoy()
