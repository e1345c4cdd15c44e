"""The lab's command line: ``python -m sb3_pfpn.experiments.<group> <study> [args...]``.

Each group's ``__main__.py`` names its studies (a module of the group with ``main(argv)``) with a
one-line description and hands its arguments to :func:`dispatch`, which imports the study only
when it runs (listing the studies imports none of them).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Mapping, Sequence

__all__ = ["dispatch", "usage"]


def usage(group: str, studies: Mapping[str, str]) -> str:
    """The group's help: how to run a study and one line per study.

    :param group: the group's package (``sb3_pfpn.experiments.cost``)
    :param studies: study (a module of ``group``) -> one-line description
    :return: the text
    """
    width = max(map(len, studies))
    lines = [
        f"usage: python -m {group} STUDY [args...]",
        "",
        f"Run one study of {group}; `python -m {group} STUDY --help` shows its flags.",
        "",
        "studies:",
        *(f"  {name:<{width}}  {line}" for name, line in studies.items()),
    ]
    return "\n".join(lines)


def dispatch(group: str, studies: Mapping[str, str], argv: Sequence[str] | None = None) -> None:
    """Run the study named by ``argv[0]`` with the rest of ``argv``.

    No study, ``-h`` or ``--help`` prints :func:`usage` (exit 0 for the help flags, 2 for nothing);
    an unknown study exits 2 with a message naming the known ones.

    :param group: the group's package (``sb3_pfpn.experiments.cost``)
    :param studies: study (a module of ``group`` with ``main(argv)``) -> one-line description
    :param argv: the arguments (default: ``sys.argv[1:]``)
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage(group, studies))
        raise SystemExit(0 if args else 2)
    study, rest = args[0], args[1:]
    if study not in studies:
        print(usage(group, studies), file=sys.stderr)
        known = ", ".join(studies)
        print(f"\nerror: unknown study {study!r} of {group}; known studies: {known}", file=sys.stderr)
        raise SystemExit(2)
    module = importlib.import_module(f"{group}.{study}")
    # argparse names the program after sys.argv[0]: the study's --help and errors then read
    # ``usage: python -m <group> <study>`` (records take the real command line, sys.orig_argv)
    program, sys.argv = sys.argv, [f"python -m {group} {study}", *rest]
    try:
        module.main(rest)
    finally:
        sys.argv = program
