"""Aggregating benchmark results: rliable interquartile means with bootstrap CIs, a table, PNG curves.

Per (algorithm, env, policy): the IQM across seeds of the final return and of the area under
the curve, each with a 95% bootstrap confidence interval (rliable's stratified bootstrap; with
one task it resamples the seeds), plus the median and min-max. Across envs, where an anchor
score exists (rl-baselines3-zoo's benchmark of tuned Gaussian policies, docs/guide/benchmark.md
'Reference scores'), the final return divided by the anchor is aggregated the same way.
"""

from __future__ import annotations

import datetime as dt
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ANCHORS", "aggregate", "display_label", "plot_curves", "write_report"]

#: rl-baselines3-zoo benchmark scores (Gaussian, tuned, gSDE, budget in steps), from rl-baselines3-zoo's
#: benchmark.md (docs/guide/benchmark.md, 'Reference scores').
ANCHORS: dict[tuple[str, str], tuple[float, str]] = {
    ("ppo", "HalfCheetahBulletEnv-v0"): (2925.0, "2M"),
    ("ppo", "AntBulletEnv-v0"): (2866.0, "2M"),
    ("ppo", "ReacherBulletEnv-v0"): (17.1, "1M"),
    ("a2c", "HalfCheetahBulletEnv-v0"): (2107.0, "2M"),
    ("a2c", "AntBulletEnv-v0"): (2497.0, "2M"),
    ("a2c", "ReacherBulletEnv-v0"): (15.0, "2M"),
    ("sac", "HalfCheetahBulletEnv-v0"): (2792.0, "1M"),
    ("sac", "AntBulletEnv-v0"): (3073.0, "1M"),
    ("sac", "ReacherBulletEnv-v0"): (18.1, "300k"),
}
_REPS = 2000


#: Algorithms whose PFPN policies take the on-policy logits-gain default.
_ON_POLICY = frozenset({"ppo", "a2c"})


def display_label(record: dict[str, Any]) -> str:
    """A record's policy label, written against the package's current PFPN defaults.

    The label in a record is its job's (the family, the policy kwargs and hyperparameters the job
    named). An
    on-policy PFPN run whose effective logits-layer gain differs from today's default
    (:data:`~sb3_pfpn.common.options.ON_POLICY_LOGITS_GAIN`) shows it (``pfpn10[logits_gain=0.01]``),
    and one that named today's default explicitly shows none, so every table and plot groups
    runs by what they ran with. A record whose settings name no gain was made with the 0.1 default,
    :data:`~sb3_pfpn.common.options.LEGACY_ON_POLICY_LOGITS_GAIN`.

    :param record: a runner record (``job``, ``settings``, ``label``)
    :return: the label to show and group by
    """
    from sb3_pfpn.common.options import LEGACY_ON_POLICY_LOGITS_GAIN, ON_POLICY_LOGITS_GAIN

    job = record["job"]
    if job.get("family") != "pfpn" or job.get("algo") not in _ON_POLICY or "settings" not in record:
        return str(record["label"])
    gain = record["settings"]["policy_kwargs"].get("logits_gain", LEGACY_ON_POLICY_LOGITS_GAIN)
    # the job's own hyperparameters (grid variants such as ent_coef) name the run as in Job.label
    knobs = {k: v for k, v in {**job.get("policy_kwargs", {}), **job.get("hyperparams", {})}.items() if k != "logits_gain"}
    if gain is not None and gain != ON_POLICY_LOGITS_GAIN:
        knobs["logits_gain"] = gain
    label = f"pfpn{job['n_particles']}"
    return label + ("[" + ",".join(f"{k}={v}" for k, v in sorted(knobs.items())) + "]" if knobs else "")


def _iqm_ci(scores: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """IQM and its 95% CI of ``scores`` ``(n_runs, n_tasks)`` (rliable)."""
    from rliable import library as rly
    from rliable import metrics

    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    point, interval = rly.get_interval_estimates({"x": scores}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=_REPS)
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def aggregate(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-cell and cross-env statistics.

    :param records: results-file records (the latest record of a key wins)
    :return: ``{"cells": [...], "normalized": [...]}``; a cell is one (algo, env, label) with
        its seeds, per-seed finals, IQM/CI of final return and AUC, median, min, max
    """
    latest = {r["key"]: r for r in records}
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in latest.values():
        groups[(r["job"]["algo"], r["job"]["env_id"], display_label(r))].append(r)
    cells = []
    for (algo, env_id, label), rs in sorted(groups.items()):
        rs.sort(key=lambda r: r["job"]["seed"])
        finals = np.array([r["final_return"] for r in rs])
        aucs = np.array([r["auc"] for r in rs])
        cells.append(
            {
                "algo": algo,
                "env": env_id,
                "label": label,
                "seeds": [r["job"]["seed"] for r in rs],
                "timesteps": sorted({r["job"]["timesteps"] for r in rs}),
                "finals": finals.tolist(),
                "final_iqm": _iqm_ci(finals[:, None]),
                "auc_iqm": _iqm_ci(aucs[:, None]),
                "final_median": float(np.median(finals)),
                "final_min": float(finals.min()),
                "final_max": float(finals.max()),
                "steps_per_s_median": float(np.median([r["steps_per_s"] for r in rs])),
            }
        )
    normalized = []
    by_algo_label: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for cell in cells:
        if (cell["algo"], cell["env"]) in ANCHORS:
            by_algo_label[(cell["algo"], cell["label"])].append(cell)
    for (algo, label), cs in sorted(by_algo_label.items()):
        n = min(len(c["finals"]) for c in cs)  # rliable needs as many runs on every task
        if len(cs) < 2 or n < 1:
            continue
        scores = np.array([[c["finals"][i] / ANCHORS[(algo, c["env"])][0] for c in cs] for i in range(n)])
        normalized.append({"algo": algo, "label": label, "envs": [c["env"] for c in cs], "runs": n, "iqm": _iqm_ci(scores)})
    return {"cells": cells, "normalized": normalized}


def _fmt(stat: tuple[float, float, float], digits: int = 1) -> str:
    return f"{stat[0]:.{digits}f} [{stat[1]:.{digits}f}, {stat[2]:.{digits}f}]"


def _settings_lines(records: list[dict[str, Any]]) -> list[str]:
    """Where the records' hyperparameters come from: the runner's grid, zoo entries (``sb3_pfpn.zoo.records``), or both."""
    zoo = any(r["job"].get("family") == "zoo" for r in records)
    lines = []
    if not zoo or not all(r["job"].get("family") == "zoo" for r in records):
        lines.append(
            "- settings: `sb3_pfpn/benchmark/grid.py` (the same for every policy of an algorithm; each record "
            "in the JSONL file carries its full settings)"
        )
    if zoo:
        lines.append(
            "- zoo runs: trained by rl_zoo3 with each run's own hyperparameter entry (its `config.yml`, kept in "
            "the record's `settings`) and evaluated by the zoo's `EvalCallback`; records made with "
            "`python -m sb3_pfpn.zoo.records`"
        )
    return lines


def write_report(records: list[dict[str, Any]], path: str | Path, title: str, command: str | None = None) -> dict[str, Any]:
    """Write the markdown table of :func:`aggregate` (with date, machine and versions of the runs).

    :param records: results-file records
    :param path: the markdown file
    :param title: its heading
    :param command: the command that produced the results (shown in the file)
    :return: the aggregate
    """
    stats = aggregate(records)
    machines = sorted({f"{r['machine']['cpu_model']} ({r['machine']['cpu_count']} cores)" for r in records})
    dates = sorted(r["machine"]["date"][:10] for r in records)
    versions = records[-1]["machine"] if records else {}
    lines = [f"# {title}", ""]
    if command:
        lines.append(f"- command: `{command}`")
    lines += [
        f"- runs: {len(records)}, dated {dates[0]} to {dates[-1]}" if records else "- runs: none",
        f"- machine(s): {'; '.join(machines)}",
        f"- versions (last run): python {versions.get('python')}, torch {versions.get('torch')}, "
        f"stable-baselines3 {versions.get('stable_baselines3')}, gymnasium {versions.get('gymnasium')}, "
        f"sb3_pfpn {versions.get('sb3_pfpn')}",
        *_settings_lines(records),
        "- final = the last deterministic evaluation; AUC = area under the eval curve / timesteps; IQM with "
        f"95% bootstrap CI (rliable, {_REPS} reps) across seeds",
        "",
        "| algo | env | policy | seeds | steps | final IQM [95% CI] | AUC IQM [95% CI] | final median (min to max) "
        "| steps/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in stats["cells"]:
        steps = "/".join(f"{t // 1000}k" for t in c["timesteps"])
        lines.append(
            f"| {c['algo']} | {c['env']} | {c['label']} | {len(c['seeds'])} | {steps} | {_fmt(c['final_iqm'])} | "
            f"{_fmt(c['auc_iqm'])} | {c['final_median']:.1f} ({c['final_min']:.1f} to {c['final_max']:.1f}) | "
            f"{c['steps_per_s_median']:.0f} |"
        )
    if stats["normalized"]:
        lines += [
            "",
            "Final return divided by the rl-baselines3-zoo anchor (Gaussian, tuned, gSDE, longer budget; "
            "docs/guide/benchmark.md), IQM across all runs of all listed envs:",
            "",
            "| algo | policy | envs | runs per env | normalized final IQM [95% CI] |",
            "|---|---|---|---|---|",
        ]
        for n in stats["normalized"]:
            envs = ", ".join(f"{e} ({ANCHORS[(n['algo'], e)][0]:g} at {ANCHORS[(n['algo'], e)][1]})" for e in n["envs"])
            lines.append(f"| {n['algo']} | {n['label']} | {envs} | {n['runs']} | {_fmt(n['iqm'], 3)} |")
    lines += ["", f"Table written {dt.date.today().isoformat()}.", ""]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(lines), encoding="utf-8")
    return stats


def plot_curves(records: list[dict[str, Any]], out_dir: str | Path, prefix: str = "curves") -> list[Path]:
    """One PNG per algorithm, one panel per env: the IQM across seeds of the eval return vs steps,
    95% CI shaded, one line per policy (a policy keeps its colour in every panel).

    :param records: results-file records
    :param out_dir: folder for the PNGs
    :param prefix: file-name prefix (``<prefix>_<algo>.png``)
    :return: the written files
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    latest = {r["key"]: r for r in records}
    groups: dict[str, dict[str, dict[str, list[dict[str, Any]]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for r in latest.values():
        groups[r["job"]["algo"]][r["job"]["env_id"]][display_label(r)].append(r)
    written = []
    for algo, by_env in sorted(groups.items()):
        labels = sorted({label for by_label in by_env.values() for label in by_label})
        colour = policy_colours(labels)
        cols = min(len(by_env), 3)
        rows = -(-len(by_env) // cols)
        legend_cols = min(len(labels), cols)
        legend_rows = -(-len(labels) // legend_cols)
        height = 4.5 * rows + 0.22 * legend_rows + 0.1
        fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, height), dpi=120, squeeze=False)
        for ax, (env_id, by_label) in zip(axes.flat, sorted(by_env.items()), strict=False):
            for label, rs in sorted(by_label.items()):
                longest = max(rs, key=lambda r: len(r["curve"]))["curve"]
                grid = np.array([p["timesteps"] for p in longest], dtype=float)
                ys = np.array(
                    [np.interp(grid, [p["timesteps"] for p in r["curve"]], [p["mean_return"] for p in r["curve"]]) for r in rs]
                )
                stats = np.array([_iqm_ci(ys[:, [i]]) for i in range(len(grid))])
                ax.plot(grid, stats[:, 0], color=colour[label])
                ax.fill_between(grid, stats[:, 1], stats[:, 2], color=colour[label], alpha=0.2)
            ax.set_xlabel("environment steps")
            ax.xaxis.set_major_formatter(FuncFormatter(format_steps))
            ax.set_ylabel("deterministic eval return")
            ax.set_title(env_id)
            ax.grid(alpha=0.3)
        for ax in axes.flat[len(by_env) :]:
            ax.set_visible(False)
        handles = [plt.Line2D([], [], color=colour[label]) for label in labels]
        names = []
        for label in labels:
            seeds = sorted({len(by_label[label]) for by_label in by_env.values() if label in by_label})
            count = f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
            names.append(f"{label} ({count} seed{'' if count == '1' else 's'})")
        fig.legend(handles, names, loc="lower center", ncol=legend_cols, fontsize=8, frameon=False)
        fig.suptitle(f"{algo.upper()}: IQM across seeds of the deterministic evaluation return, 95% CI shaded")
        rect = (0.0, (0.22 * legend_rows + 0.1) / height, 1.0, 1.0)
        written.append(save_figure(fig, Path(out_dir) / f"{prefix}_{algo}.png", rect=rect))
    return written


def policy_colours(labels: list[str]) -> dict[str, Any]:
    """A matplotlib colour per policy label (tab10, tab20 past ten labels), so that a policy keeps
    its colour in every panel of a figure."""
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20")
    return {label: cmap(i % cmap.N) for i, label in enumerate(labels)}


def format_steps(x: float, _pos: object = None) -> str:
    """An axis tick of environment steps: ``300k``, ``1.5M`` (a matplotlib ``FuncFormatter`` function)."""
    if x == 0:
        return "0"
    return f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1e3:g}k"


def save_figure(fig: Any, target: Path, rect: tuple[float, float, float, float] | None = None) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure.

    :param fig: the figure
    :param target: the PNG path
    :param rect: ``(left, bottom, right, top)`` in figure fractions that the axes are laid out in
        (room for a figure legend); the whole figure by default
    :return: ``target``
    """
    import matplotlib.pyplot as plt

    fig.tight_layout(rect=rect)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target)
    plt.close(fig)
    return target


def value_at(curve: list[dict[str, float]], steps: int) -> float:
    """The evaluation return of a curve at ``steps`` (the last evaluation at or before it).

    :param curve: ``[{"timesteps": t, "mean_return": r, ...}, ...]`` in increasing ``t``
    :param steps: env steps
    :return: the mean return of that evaluation
    """
    points = [p for p in curve if p["timesteps"] <= steps]
    if not points:
        raise ValueError(f"the curve has no evaluation at or before {steps} steps")
    return float(points[-1]["mean_return"])


def compare_at_steps(records: list[dict[str, Any]], steps: int) -> str:
    """A markdown table comparing runs at equal steps (runs of different budgets read off their curves).

    Per (env, label): seeds, deterministic evaluation return at ``steps`` (median, min to max, every
    seed listed), area under the curve up to ``steps`` / steps (median), and, for PFPN records, the
    resamplings that fired over the whole run.

    :param records: runner records (any budgets of at least ``steps``)
    :param steps: env steps to compare at
    :return: the table
    """
    from sb3_pfpn.benchmark.run import auc

    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        if r["curve"][-1]["timesteps"] >= steps:
            groups[(r["job"]["env_id"], display_label(r))].append(r)
    lines = [
        f"| env | policy | seeds | return at {steps // 1000}k, median (min to max) | per seed "
        f"| AUC to {steps // 1000}k, median | resamplings per run |",
        "|---|---|---|---|---|---|---|",
    ]
    for (env_id, label), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["job"]["seed"])
        values = [value_at(r["curve"], steps) for r in rs]
        aucs = [auc([p for p in r["curve"] if p["timesteps"] <= steps]) for r in rs]
        resampled = [str(r["particles"]["resampled_total"]) for r in rs if "particles" in r]
        per_seed = ", ".join(f"s{r['job']['seed']}: {v:.0f}" for r, v in zip(rs, values, strict=True))
        lines.append(
            f"| {env_id} | {label} | {len(rs)} | {np.median(values):.1f} ({min(values):.1f} to {max(values):.1f}) "
            f"| {per_seed} | {np.median(aucs):.1f} | {', '.join(resampled) if resampled else 'n/a'} |"
        )
    return "\n".join(lines) + "\n"
