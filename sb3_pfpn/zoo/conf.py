"""``python -m sb3_pfpn.zoo.conf ALGO``: print the path of the package's zoo YAML for ``ALGO``.

The unmodified zoo CLI reads ``--conf-file`` as a path. In a source checkout that is
``zoo_hyperparams/<algo>.yml``; after ``pip install`` the files live inside the package, so::

    python -m rl_zoo3.train --algo ppo --env AntBulletEnv-v0 \\
        --gym-packages sb3_pfpn pybullet_envs_gymnasium --conf-file "$(python -m sb3_pfpn.zoo.conf ppo)"

works in both (``sb3-pfpn-train`` finds the files by name without it).
"""

from __future__ import annotations

import sys

from sb3_pfpn.zoo.checks import packaged_conf_dir

__all__ = ["conf_file", "main"]


def conf_file(algo: str) -> str:
    """The package's zoo YAML for ``algo`` (``ppo``, ``sac``, ``dpg``, ...).

    :raises ValueError: naming the files shipped when there is none for ``algo``
    """
    path = packaged_conf_dir() / f"{algo}.yml"
    if not path.is_file():
        shipped = ", ".join(sorted(p.stem for p in packaged_conf_dir().glob("*.yml")))
        raise ValueError(f"sb3-pfpn ships no zoo hyperparameters for {algo!r} (it ships {shipped})")
    return str(path)


def main(argv: list[str] | None = None) -> None:
    """Print :func:`conf_file` of the one argument."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0] in ("-h", "--help"):
        raise SystemExit("usage: python -m sb3_pfpn.zoo.conf ALGO  (prints the path of sb3-pfpn's ALGO.yml)")
    try:
        print(conf_file(args[0]))
    except ValueError as error:
        raise SystemExit(f"python -m sb3_pfpn.zoo.conf: error: {error}") from None


if __name__ == "__main__":
    main()
