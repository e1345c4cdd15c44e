"""The PFPN ablation's report: deterministic vs stochastic returns and the PPO training diagnostics.

Reads runner records made with ``eval_stochastic=True`` (:mod:`.ablations` ``--eval-stochastic``), which
also keep every update's training statistics (``train_stats``, see
:class:`sb3_pfpn.benchmark.run.TrainStats`). Three pieces:

- :func:`returns_table`: per (env, policy) the IQM across seeds, with 95% CIs, of the final and
  the time-averaged (AUC) return, deterministic and stochastic, and the resamplings per run;
- :func:`diagnostics_table`: per (env, policy) what PPO saw at a few budgets, medians over
  seeds of the updates in a window: approx_kl, clip fraction, explained variance, the policy's
  spread (the Gaussian's std; PFPN's median particle std and its weight entropy per action
  dimension, ``log n`` for uniform weights, and its mixture std at the visited states);
- :func:`plot_diagnostics`: those quantities against steps, one figure per env;
- :func:`late_table` (``--late STEPS``): how steady each run's deterministic evaluation return is
  over its last ``STEPS`` steps (mean, standard deviation and lowest point, per seed), which a
  final-return comparison alone cannot show;
- :func:`collapse_table` (``--collapse-at STEPS``): per env, across every PFPN run of the file
  (all configurations and seeds), the Spearman rank correlation between how spread the weights
  still are at ``STEPS`` (weight entropy per dimension) and the run's final return and AUC: does
  a run that kept its weights spread end higher?

Command line (``main``; ``scripts/ablation_report.py`` runs it too): writes ``<stem>.md`` (the
runner's rliable table and curves, with the extra tables) and the PNGs next to the results.
Example (the quick-tier ablation of docs/results.md)::

    python -m sb3_pfpn.experiments.pfpn_claims ablation_report --results benchmarks/results/ablations/ablation_quick.jsonl.gz
"""

from __future__ import annotations

import argparse
import functools
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pfpn.benchmark.records import command_line, results_stem
from sb3_pfpn.benchmark.report import (
    _fmt,
    _iqm_ci,
    display_label,
    format_steps,
    plot_curves,
    policy_colours,
    save_figure,
    write_report,
)
from sb3_pfpn.benchmark.run import load_records

__all__ = ["collapse_table", "diagnostics_table", "late_table", "main", "plot_diagnostics", "returns_table"]

#: train_stats fields of the diagnostics, with their column titles.
DIAGNOSTICS: tuple[tuple[str, str], ...] = (
    ("approx_kl", "approx_kl"),
    ("clip_fraction", "clip fraction"),
    ("explained_variance", "explained var."),
    ("std", "Gaussian std"),
    ("action_spread", "PFPN mixture std"),
    ("std_median", "particle std (median)"),
    ("weight_entropy_per_dim", "weight entropy / dim"),
    ("top_weight_share", "top weight > 0.9 (share)"),
    ("loc_displacement", "particle mean moved"),
)


#: Families whose policy is a categorical over fixed bins (their ``entropy_loss`` is the bins' entropy).
CATEGORICAL_FAMILIES = frozenset({"discrete", "multicategorical"})


def _groups(records: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    latest = {r["key"]: r for r in records}
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in latest.values():
        groups[(r["job"]["env_id"], display_label(r))].append(r)
    return {k: sorted(v, key=lambda r: r["job"]["seed"]) for k, v in sorted(groups.items())}


def returns_table(records: list[dict[str, Any]]) -> str:
    """Markdown: deterministic and stochastic final / AUC returns per (env, policy), IQM [95% CI].

    :param records: runner records with ``final_return_stochastic`` (``eval_stochastic=True``)
    :return: the table
    """
    lines = [
        "| env | policy | seeds | final, deterministic | final, stochastic | AUC, deterministic | AUC, stochastic "
        "| resamplings per run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (env_id, label), rs in _groups(records).items():
        if any("final_return_stochastic" not in r for r in rs):
            raise ValueError(f"{env_id} {label}: records without a stochastic evaluation (run with --eval-stochastic)")
        cols = [
            _fmt(_iqm_ci(np.array([[r[k]] for r in rs])))
            for k in ("final_return", "final_return_stochastic", "auc", "auc_stochastic")
        ]
        resampled = ", ".join(str(r["particles"]["resampled_total"]) for r in rs) if "particles" in rs[0] else "n/a"
        lines.append(f"| {env_id} | {label} | {len(rs)} | {' | '.join(cols)} | {resampled} |")
    return "\n".join(lines) + "\n"


def late_table(records: list[dict[str, Any]], last: int) -> str:
    """Markdown: the deterministic evaluation return over each run's last ``last`` steps, per (env, policy).

    Per seed (in seed order, ``/``-separated) the mean, the standard deviation and the lowest of
    the evaluations at ``t >= T - last``, ``T`` the run's last evaluation step.

    :param records: runner records (their ``curve``)
    :param last: env steps of the window, > 0
    :return: the table
    """
    if last <= 0:
        raise ValueError(f"the late window must be > 0 env steps, got {last}")
    lines = [
        "| env | policy | seeds | evaluations per run | mean | std | lowest |",
        "|---|---|---|---|---|---|---|",
    ]
    for (env_id, label), rs in _groups(records).items():
        cols: list[list[str]] = [[], [], [], []]
        for r in rs:
            end = r["curve"][-1]["timesteps"]
            y = np.array([p["mean_return"] for p in r["curve"] if p["timesteps"] >= end - last], dtype=float)
            for col, value in zip(cols, (len(y), y.mean(), y.std(), y.min()), strict=True):
                col.append(str(value) if isinstance(value, int) else f"{value:.0f}")
        lines.append(f"| {env_id} | {label} | {len(rs)} | " + " | ".join(" / ".join(c) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def _window_mean(record: dict[str, Any], field: str, t: int, window: int) -> float | None:
    """Mean of one train_stats field over the updates in ``(t - window, t]``; None if there are none."""
    steps, values = _series(record, field)
    mask = (steps > t - window) & (steps <= t)
    return float(values[mask].mean()) if mask.any() else None


def collapse_table(records: list[dict[str, Any]], at: int, window: int = 20_000) -> str:
    """Markdown: per env, does a PFPN run whose weights stayed spread end higher?

    Across every PFPN run of an env (all configurations and seeds; the Gaussian and the
    categorical baselines are left out), the Spearman rank correlation (with its two-sided p-value,
    ``scipy.stats.spearmanr``) between the run's weight entropy per action dimension averaged
    over the updates in ``(at - window, at]`` and its final deterministic return, and its AUC.
    A negative rho: runs that kept their weights spread ended lower. ``-`` where fewer than 3 runs
    have the entropy at ``at`` or a column is constant.

    :param records: runner records with ``train_stats``
    :param at: env steps at which the weight entropy is read, > 0
    :param window: env steps of updates averaged, > 0
    :return: the table
    """
    from scipy.stats import spearmanr

    if at <= 0 or window <= 0:
        raise ValueError(f"--collapse-at and the window must be > 0 env steps, got {at} and {window}")
    latest = {r["key"]: r for r in records}
    per_env: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    for r in latest.values():
        if r["job"]["family"] != "pfpn" or "train_stats" not in r:
            continue
        entropy = _window_mean(r, "weight_entropy_per_dim", at, window)
        if entropy is not None:
            per_env[r["job"]["env_id"]].append((entropy, float(r["final_return"]), float(r["auc"])))
    lines = [
        f"| env | PFPN runs | weight entropy / dim at {at // 1000}k (lowest to highest) "
        "| rho with the final return [p] | rho with the AUC [p] |",
        "|---|---|---|---|---|",
    ]
    for env_id, rows in sorted(per_env.items()):
        x = np.array(rows)
        cells = []
        for col in (1, 2):
            if len(x) < 3 or np.ptp(x[:, 0]) == 0 or np.ptp(x[:, col]) == 0:
                cells.append("-")
                continue
            rho, p_value = spearmanr(x[:, 0], x[:, col])
            cells.append(f"{rho:.2f} [{p_value:.2g}]")
        spread = f"{x[:, 0].min():.2f} to {x[:, 0].max():.2f}"
        lines.append(f"| {env_id} | {len(x)} | {spread} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"


@functools.cache
def _action_dim(env_id: str) -> int:
    """Number of action dimensions of an env (the product of its Box shape)."""
    import gymnasium as gym

    from sb3_pfpn.benchmark.run import check_env_id

    check_env_id(env_id)
    env = gym.make(env_id)
    try:
        return int(np.prod(env.action_space.shape))  # type: ignore[arg-type]
    finally:
        env.close()


def _series(record: dict[str, Any], field: str) -> tuple[np.ndarray, np.ndarray]:
    """``(timesteps, values)`` of one train_stats field.

    ``weight_entropy_per_dim`` is PFPN's weight entropy divided by the action dimension, and for
    the categorical baselines (DISCRETE, SB3's MultiCategorical) their bins' entropy per dimension,
    ``-entropy_loss / m`` (SB3 logs the mean of the exact summed categorical entropy), so the two
    kinds of categorical weights can be compared (uniform: ``log n_particles``, ``log n_bins``).
    """
    stats = record["train_stats"]
    if field == "weight_entropy_per_dim":
        m = _action_dim(record["job"]["env_id"])
        if record["job"]["family"] in CATEGORICAL_FAMILIES:
            points = [(s["timesteps"], -s["entropy_loss"] / m) for s in stats if "entropy_loss" in s]
        else:
            points = [(s["timesteps"], s["weight_entropy"] / m) for s in stats if "weight_entropy" in s]
    else:
        points = [(s["timesteps"], s[field]) for s in stats if field in s]
    if not points:
        return np.array([]), np.array([])
    t, v = zip(*points, strict=True)
    return np.asarray(t, dtype=float), np.asarray(v, dtype=float)


def diagnostics_table(
    records: list[dict[str, Any]], at: tuple[int, ...] = (50_000, 150_000, 300_000), window: int = 20_000
) -> str:
    """Markdown: the median over seeds of each diagnostic, averaged over the updates in
    ``(t - window, t]`` for each ``t`` in ``at``; ``-`` where a policy does not log it.

    :param records: runner records with ``train_stats``
    :param at: budgets to read at
    :param window: env steps of updates averaged per budget
    :return: the table
    """
    head = " | ".join(title for _, title in DIAGNOSTICS)
    lines = [f"| env | policy | steps | {head} |", "|---|---|---|" + "---|" * len(DIAGNOSTICS)]
    for (env_id, label), rs in _groups(records).items():
        for t in at:
            cells = []
            for field, _ in DIAGNOSTICS:
                values = (_window_mean(r, field, t, window) for r in rs)
                per_seed = [v for v in values if v is not None]
                cells.append(f"{np.median(per_seed):.3g}" if per_seed else "-")
            lines.append(f"| {env_id} | {label} | {t // 1000}k | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"


def plot_diagnostics(records: list[dict[str, Any]], out_dir: str | Path, prefix: str = "diagnostics") -> list[Path]:
    """One PNG per env: each diagnostic against steps, the median over seeds per policy, and the
    deterministic evaluation return (median over seeds, the seeds' range shaded).

    A policy keeps its colour in every panel.

    :param records: runner records with ``train_stats``
    :param out_dir: folder for the PNGs
    :param prefix: file-name prefix (``<prefix>_<env>.png``)
    :return: the written files
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    steps_format = FuncFormatter(format_steps)
    by_env: dict[str, dict[str, list[dict[str, Any]]]] = defaultdict(dict)
    for (env_id, label), rs in _groups(records).items():
        by_env[env_id][label] = rs
    written = []
    for env_id, by_label in sorted(by_env.items()):
        labels = sorted(by_label)
        colour = policy_colours(labels)
        fig, axes = plt.subplots(2, 5, figsize=(22, 7), dpi=110)
        for ax, (field, title) in zip(axes.flat, DIAGNOSTICS, strict=False):
            for label in labels:
                series = [_series(r, field) for r in by_label[label]]
                series = [s for s in series if len(s[0])]
                if not series:
                    continue
                n = min(len(s[0]) for s in series)
                steps = series[0][0][:n]
                median = np.median([s[1][:n] for s in series], axis=0)
                ax.plot(steps, median, label=f"{label} ({len(series)})", lw=1.2, color=colour[label])
            ax.set_title(title)
            ax.set_xlabel("environment steps")
            ax.xaxis.set_major_formatter(steps_format)
            ax.grid(alpha=0.3)
            if field == "approx_kl":
                ax.set_yscale("log")
        ax = axes.flat[len(DIAGNOSTICS)]
        for label in labels:
            curves = [[(p["timesteps"], p["mean_return"]) for p in r["curve"]] for r in by_label[label]]
            n = min(map(len, curves))
            steps = np.array([t for t, _ in curves[0][:n]], dtype=float)
            returns = np.array([[y for _, y in c[:n]] for c in curves], dtype=float)
            ax.plot(steps, np.median(returns, axis=0), lw=1.2, color=colour[label], label=label)
            if len(curves) > 1:
                ax.fill_between(steps, returns.min(axis=0), returns.max(axis=0), color=colour[label], alpha=0.15, lw=0)
        ax.set_title("evaluation return (deterministic)")
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(steps_format)
        ax.grid(alpha=0.3)
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"PPO on {env_id}: per-update statistics and evaluation return, median over seeds")
        written.append(save_figure(fig, Path(out_dir) / f"{prefix}_{env_id}.png"))
    return written


def main(argv: list[str] | None = None) -> None:
    """Parse the flags and write ``<stem>.md`` (with the extra tables) and the PNGs next to the results."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", required=True, help="JSONL records of scripts/run_ablation.py --eval-stochastic")
    parser.add_argument("--out-dir", default=None, help="folder for the tables and PNGs (default: next to --results)")
    parser.add_argument(
        "--at", type=int, nargs="+", default=[50_000, 150_000, 300_000], help="budgets of the diagnostics table"
    )
    parser.add_argument("--window", type=int, default=20_000, help="env steps of updates averaged at each budget")
    parser.add_argument("--title", default="PFPN ablation", help="the table's title")
    parser.add_argument(
        "--no-curves",
        action="store_true",
        help="skip the learning-curve PNGs (the diagnostics figure has the evaluation return too)",
    )
    parser.add_argument(
        "--late",
        type=int,
        default=None,
        help="add a table of each run's deterministic evaluation return over its last LATE env steps",
    )
    parser.add_argument(
        "--collapse-at",
        type=int,
        default=None,
        help="add the rank correlation, across the PFPN runs of each env, of the weight entropy at COLLAPSE_AT "
        "env steps with the final return and the AUC",
    )
    args = parser.parse_args(argv)
    for flag, value in (("--late", args.late), ("--collapse-at", args.collapse_at), ("--window", args.window)):
        if value is not None and value <= 0:
            parser.error(f"{flag} must be > 0 env steps, got {value}")
    results = Path(args.results)
    out = Path(args.out_dir) if args.out_dir else results.parent
    records = load_records(results)
    if not records:
        raise SystemExit(f"{results} holds no records")
    stem = results_stem(results).name
    table = out / f"{stem}.md"
    write_report(records, table, f"{args.title}: {stem}", command_line())
    if not args.no_curves:
        plot_curves(records, out, prefix=stem)
    plot_diagnostics(records, out, prefix=f"{stem}_diagnostics")
    extra = [
        "## Deterministic and stochastic evaluation",
        "",
        "IQM across seeds [95% bootstrap CI] of the last evaluation and of the time-averaged return, "
        "the same eval env and episodes for both policies.",
        "",
        returns_table(records),
        "## What PPO saw",
        "",
        f"Median over seeds of each quantity averaged over the updates of the {args.window // 1000}k steps up to "
        "each budget (SB3's `train/*` values; weight entropy per action dimension, of PFPN's weights or of DISCRETE's "
        "bins, is log(n) for uniform weights).",
        "",
        diagnostics_table(records, at=tuple(args.at), window=args.window),
    ]
    if args.late is not None:
        extra += [
            "",
            "## How steady the end of each run is",
            "",
            f"The deterministic evaluation return over each run's last {args.late // 1000}k steps: per seed "
            "(in seed order), the mean, the standard deviation and the lowest of those evaluations.",
            "",
            late_table(records, args.late),
        ]
    if args.collapse_at is not None:
        extra += [
            "",
            "## Weight collapse against return",
            "",
            f"Across every PFPN run of each env (all configurations and seeds), the Spearman rank correlation "
            f"between the run's weight entropy per action dimension (averaged over the updates of the "
            f"{args.window // 1000}k steps up to {args.collapse_at // 1000}k) and its final deterministic return, "
            "and its AUC, with the two-sided p-value. Negative: the runs whose weights stayed spread ended lower.",
            "",
            collapse_table(records, args.collapse_at, window=args.window),
        ]
    with table.open("a", encoding="utf-8") as f:
        f.write("\n".join(extra))
    print(table.read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
