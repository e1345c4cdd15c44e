"""``python -m sb3_pfpn.zoo.study``: an Optuna study of ``sb3-pfpn-train -optimize`` as a markdown table.

The zoo writes its own report (``report_*.csv``) only when a worker finishes and only for that
worker's trials; this reads the shared study itself, so it works while workers still run and
across machines::

    python -m sb3_pfpn.zoo.study --storage logs/pfpn_sac.log --study-name pfpn_sac
    python -m sb3_pfpn.zoo.study --storage sqlite:///logs/study.db --study-name pfpn_sac --out study.md

Every trial is listed (complete ones best first, then pruned, failed and running ones), with its
value, its params, the ``--trial-id`` that retrains it and how long it ran.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from sb3_pfpn.zoo.optimize import open_storage

__all__ = ["main", "study_rows", "study_table"]


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def study_rows(storage: str, study_name: str) -> tuple[str, list[dict[str, Any]]]:
    """The trials of a study, best complete trial first.

    :param storage: the zoo's ``--storage`` value (a ``.log`` journal file or an RDB URL)
    :param study_name: the zoo's ``--study-name``
    :return: the study's direction (``maximize`` or ``minimize``) and one dict per trial
        (``number``, ``state``, ``value``, ``params``, ``seconds``)
    :raises ValueError: for a storage that cannot be opened or a study it does not hold
    """
    import optuna

    opened = open_storage(storage)
    try:
        study = optuna.load_study(study_name=study_name, storage=opened)
    except KeyError:
        names = optuna.get_all_study_names(storage=opened)
        raise ValueError(f"--study-name {study_name!r} is not in {storage} (its studies: {names})") from None
    direction = study.direction.name.lower()
    sign = -1.0 if direction == "maximize" else 1.0
    order = {"COMPLETE": 0, "PRUNED": 1, "FAIL": 2, "RUNNING": 3, "WAITING": 4}
    rows: list[dict[str, Any]] = []
    for trial in study.get_trials(deepcopy=False):
        seconds = None
        if trial.datetime_start is not None and trial.datetime_complete is not None:
            seconds = (trial.datetime_complete - trial.datetime_start).total_seconds()
        rows.append(
            {
                "number": trial.number,
                "state": trial.state.name,
                "value": trial.value,
                "params": dict(trial.params),
                "seconds": seconds,
            }
        )
    rows.sort(
        key=lambda r: (
            order.get(r["state"], 5),
            sign * r["value"] if r["value"] is not None and math.isfinite(r["value"]) else math.inf,
            r["number"],
        )
    )
    return direction, rows


def study_table(storage: str, study_name: str) -> str:
    """The study as markdown: a summary line and one table row per trial.

    :param storage: the zoo's ``--storage`` value
    :param study_name: the zoo's ``--study-name``
    :return: the markdown text
    """
    direction, rows = study_rows(storage, study_name)
    names = sorted({name for row in rows for name in row["params"]})
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["state"]] = counts.get(row["state"], 0) + 1
    states = ", ".join(f"{n} {state.lower()}" for state, n in sorted(counts.items()))
    lines = [
        f"# Optuna study `{study_name}`",
        "",
        f"- storage: `{storage}`; direction: {direction}; {len(rows)} trials ({states or 'none'})",
        "- value: the zoo's objective, the mean return of its last evaluation of the trial (pruned: the last one reported)",
    ]
    best = next((row for row in rows if row["state"] == "COMPLETE"), None)
    if best is not None:
        params = ", ".join(f"{k}={_fmt(v)}" for k, v in sorted(best["params"].items()))
        lines.append(f"- best: trial {best['number']}, value {_fmt(best['value'])}: {params}")
    lines += ["", "| trial | state | value | " + " | ".join(names) + " | seconds |", "|" + "---|" * (len(names) + 4)]
    for row in rows:
        cells = [_fmt(row["params"].get(name, "")) for name in names]
        seconds = "" if row["seconds"] is None else f"{row['seconds']:.0f}"
        value = "" if row["value"] is None else _fmt(row["value"])
        lines.append(f"| {row['number']} | {row['state'].lower()} | {value} | " + " | ".join(cells) + f" | {seconds} |")
    lines.append("")
    lines.append("Retrain a trial with the zoo's `--storage` / `--study-name` and `--trial-id N` (N > 0: rl_zoo3 ignores 0).")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Print (or write) the table of a study.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    """
    parser = argparse.ArgumentParser(prog="python -m sb3_pfpn.zoo.study", description=__doc__.split("\n\n")[0])
    parser.add_argument("--storage", required=True, help="the zoo's --storage: a .log journal file or an RDB URL")
    parser.add_argument("--study-name", required=True, help="the zoo's --study-name")
    parser.add_argument("--out", default=None, help="write the markdown here instead of printing it")
    args = parser.parse_args(argv)
    if args.storage.endswith(".log") and not Path(args.storage).is_file():
        parser.error(f"--storage {args.storage}: no such journal file")
    try:
        text = study_table(args.storage, args.study_name)
    except ValueError as error:
        parser.error(str(error))
    if args.out is None:
        print(text, end="")
    else:
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
