"""Tables and figures of the multi-goal experiment, rebuilt from its JSONL records.

:func:`write_report` writes ``<out>.md`` and ``<out>.json`` next to the records and three
figures, ``<figures>/<stem>_density.png`` (action density at the start state, one panel per
policy and seed), ``<stem>_rollouts.png`` (rollouts drawn on the plane) and
``<stem>_learning.png`` (training return per rollout), ``stem`` being the records' file stem.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from sb3_pfpn.benchmark.run import load_records
from sb3_pfpn.envs.multigoal import GOALS_1D, GOALS_2D

matplotlib.use("Agg")
import matplotlib.pyplot as plt

__all__ = ["start_modes", "summarise", "write_report"]

#: Rollouts at the end of training that the "final training return" averages.
LAST_ROLLOUTS = 10
ORDER = ("gaussian", "pfpn", "discrete")
LABELS = {"gaussian": "Gaussian", "pfpn": "PFPN", "discrete": "DISCRETE"}


def _by_policy(records: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in sorted(records, key=lambda r: (ORDER.index(r["policy"]) if r["policy"] in ORDER else 9, r["seed"])):
        groups.setdefault(r["policy"], []).append(r)
    return groups


def _mean_sd(values: list[float]) -> str:
    if len(values) < 2:
        return f"{values[0]:.3f}" if values else "-"
    return f"{statistics.mean(values):.3f} ± {statistics.stdev(values):.3f}"


def start_modes(marg: dict[str, Any], rel: float = 0.1) -> int:
    """Modes of the start-state action distribution: grid points (bins for DISCRETE) that are a
    local maximum of the joint density (probability) over their neighbours, at least ``rel`` times
    the largest value.

    :param marg: a record's ``start_marginals``, ``p`` of shape ``(m, G)``, ``m`` in {1, 2}
    :param rel: smallest mode height relative to the highest
    :return: the number of modes
    """
    p = np.asarray(marg["p"], dtype=np.float64)
    z = p[0] if len(p) == 1 else p[1][:, None] * p[0][None, :]
    padded = np.pad(z, 1, constant_values=-np.inf)
    peak = z >= rel * z.max()
    for shift in np.ndindex(*(3,) * z.ndim):
        if all(s == 1 for s in shift):
            continue
        window = tuple(slice(s, s + n) for s, n in zip(shift, z.shape, strict=True))
        peak &= z >= padded[window]
    return int(peak.sum())


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-policy summary (no paths, no marginals).

    :param records: records of one env and budget
    :return: ``{policy: {seeds, final_train_return, eval_return, success, distinct_goals,
        distinct_goals_5pct, goal_counts, deterministic_goal, ...}}``, lists in seed order
    """
    out: dict[str, Any] = {}
    for policy, runs in _by_policy(records).items():
        det = []
        for r in runs:
            counts = r["deterministic"]["goal_counts"]
            det.append(int(np.argmax(counts)) if sum(counts) else None)
        out[policy] = {
            "seeds": [r["seed"] for r in runs],
            "final_train_return": [
                round(float(np.mean([p["mean_return"] for p in r["curve"][-LAST_ROLLOUTS:]])), 4) for r in runs
            ],
            "eval_return": [r["stochastic"]["mean_return"] for r in runs],
            "success": [round(1 - r["stochastic"]["unreached"] / r["stochastic"]["episodes"], 4) for r in runs],
            "start_modes": [start_modes(r["start_marginals"]) for r in runs],
            "distinct_goals": [r["stochastic"]["distinct_goals"] for r in runs],
            "distinct_goals_5pct": [r["stochastic"]["distinct_goals_5pct"] for r in runs],
            "goal_counts": [r["stochastic"]["goal_counts"] for r in runs],
            "unreached": [r["stochastic"]["unreached"] for r in runs],
            "deterministic_goal": det,
            "deterministic_return": [r["deterministic"]["mean_return"] for r in runs],
            "train_wall_s": [r["train_wall_s"] for r in runs],
            "load_avg_1m": [r["load_avg_1m"] for r in runs],
        }
        if policy == "pfpn":
            out[policy]["resampled_total"] = [r.get("particles", {}).get("resampled_total") for r in runs]
            out[policy]["particle_std_median"] = [
                round(float(np.median(r["particles"]["std"])), 4) if "particles" in r else None for r in runs
            ]
    return out


def _goal_names(goals: tuple[tuple[float, ...], ...]) -> list[str]:
    return ["(" + ", ".join(f"{v:+g}" for v in g) + ")" for g in goals]


def _markdown(records: list[dict[str, Any]], summary: dict[str, Any], goals: tuple[tuple[float, ...], ...]) -> str:
    first = records[0]
    machine = first["machine"]
    loads = [r["load_avg_1m"] for r in records]
    n_eval = first["stochastic"]["episodes"]
    lines = [
        f"# Multi-goal toy: {first['env_id']}, {first['timesteps']:,} steps per run",
        "",
        f"Command: `{machine['command']}`; {len(records)} runs, {machine['cpu_count']}-core CPU "
        f"({machine['cpu_model']}), started {min(r['machine']['date'] for r in records)}, 1-minute load "
        f"average {min(loads):.1f}-{max(loads):.1f} (timings are under that load). PPO settings: the "
        "reference's (`sb3_pfpn.experiments.pfpn_claims.multigoal.PPO_KWARGS`).",
        "",
        f"Final training return = mean episode return of the last {LAST_ROLLOUTS} rollouts (stochastic "
        f"policy); eval = {n_eval} stochastic episodes from the start state after training; distinct goals = "
        "goals reached by at least one of them (>= 5%: by at least 5% of them); start-state modes = local "
        "maxima of the action density (DISCRETE: of the bin probabilities) at the start state that reach 10% "
        "of its maximum; deterministic = the goal the one deterministic rollout ends in (the env is "
        "deterministic). Mean ± sd over seeds.",
        "",
        "| policy | seeds | final train return | eval return | success | start-state modes per seed "
        "| distinct goals per seed | distinct (>= 5%) per seed | deterministic goal per seed "
        "| train wall s (median) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    names = _goal_names(goals)
    for policy, s in summary.items():
        det = ", ".join("none" if g is None else names[g] for g in s["deterministic_goal"])
        lines.append(
            f"| {LABELS.get(policy, policy)} | {len(s['seeds'])} | {_mean_sd(s['final_train_return'])} "
            f"| {_mean_sd(s['eval_return'])} | {_mean_sd(s['success'])} "
            f"| {' '.join(map(str, s['start_modes']))} | {' '.join(map(str, s['distinct_goals']))} "
            f"| {' '.join(map(str, s['distinct_goals_5pct']))} "
            f"| {det} | {statistics.median(s['train_wall_s']):.0f} |"
        )
    lines += ["", f"Stochastic episodes ending in each goal ({', '.join(names)}; rest: cut at 10 steps):", ""]
    lines += ["| policy | seed | " + " | ".join(names) + " | none |", "|---|---|" + "---|" * (len(names) + 1)]
    for policy, s in summary.items():
        for seed, counts, none in zip(s["seeds"], s["goal_counts"], s["unreached"], strict=True):
            lines.append(f"| {LABELS.get(policy, policy)} | {seed} | " + " | ".join(map(str, counts)) + f" | {none} |")
    if "pfpn" in summary:
        pfpn = summary["pfpn"]
        lines += [
            "",
            f"PFPN particles resampled in all, per seed: {pfpn['resampled_total']}; median particle std at the "
            f"end, per seed: {pfpn['particle_std_median']} (at initialisation: one spacing, 2/9 = 0.222).",
        ]
    return "\n".join(lines) + "\n"


def _joint(marg: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Grid (or bin values) and the 2-D outer product ``p_y[:, None] * p_x[None, :]``."""
    x, p = np.asarray(marg["x"]), np.asarray(marg["p"])
    return x, p[1][:, None] * p[0][None, :]


def _edges(x: np.ndarray) -> np.ndarray:
    mid = (x[1:] + x[:-1]) / 2
    return np.concatenate([[x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]])


def _decorate(ax: Any, goals: tuple[tuple[float, ...], ...], threshold: float = 0.1) -> None:
    ax.plot([-1, 1, 1, -1, -1], [-1, -1, 1, 1, -1], "w--", lw=0.6)
    for g in goals:
        ax.add_patch(plt.Circle((g[0], g[1]), threshold, fill=False, color="red", lw=1.0))
    ax.set_aspect("equal")
    ax.set_xticks([-1, 0, 1])
    ax.set_yticks([-1, 0, 1])


def _grid_figure(groups: dict[str, list[dict[str, Any]]]) -> tuple[Any, np.ndarray]:
    n_cols = max(len(v) for v in groups.values())
    fig, axes = plt.subplots(len(groups), n_cols, figsize=(2.4 * n_cols, 2.5 * len(groups)), squeeze=False)
    return fig, axes


def _density_figure(groups: dict[str, list[dict[str, Any]]], goals: Any, path: Path) -> None:
    fig, axes = _grid_figure(groups)
    one_d = len(goals[0]) == 1
    for row, (policy, runs) in enumerate(groups.items()):
        for col, r in enumerate(runs):
            ax, marg = axes[row, col], r["start_marginals"]
            if one_d:
                x, p = np.asarray(marg["x"]), np.asarray(marg["p"][0])
                if marg["kind"] == "mass":
                    ax.bar(x, p, width=0.8 * (x[1] - x[0]))
                else:
                    ax.plot(x, p)
                for g in goals:
                    ax.axvline(g[0], color="red", lw=0.8)
            else:
                x, z = _joint(marg)
                if marg["kind"] == "mass":
                    e = _edges(x)
                    ax.pcolormesh(e, e, z, cmap="viridis", shading="flat")
                else:
                    ax.imshow(z, origin="lower", extent=(x[0], x[-1], x[0], x[-1]), cmap="viridis")
                _decorate(ax, goals)
                ax.set_xlim(x[0] - 0.05, x[-1] + 0.05)
                ax.set_ylim(x[0] - 0.05, x[-1] + 0.05)
            unit = "bin probability" if marg["kind"] == "mass" else "density"
            ax.set_title(f"{LABELS.get(policy, policy)} seed {r['seed']}\n({unit})", fontsize=8)
    for ax in axes.flat:
        if not ax.has_data():
            ax.axis("off")
    legend = "red: goals (episodes end within sqrt(0.1))" if one_d else "colour scale per panel; red: goals, radius 0.1"
    fig.suptitle(f"Action distribution at the start state\n({legend})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _rollout_figure(groups: dict[str, list[dict[str, Any]]], goals: Any, path: Path) -> None:
    fig, axes = _grid_figure(groups)
    one_d = len(goals[0]) == 1
    for row, (policy, runs) in enumerate(groups.items()):
        for col, r in enumerate(runs):
            ax = axes[row, col]
            for p in r["stochastic"]["paths"]:
                p = np.asarray(p)
                if one_d:
                    ax.plot(np.arange(len(p)), p[:, 0], color="tab:blue", alpha=0.5, lw=0.8)
                else:
                    ax.plot(p[:, 0], p[:, 1], color="tab:blue", alpha=0.5, lw=0.8, marker=".", ms=2)
            det = np.asarray(r["deterministic"]["paths"][0])
            if one_d:
                ax.plot(np.arange(len(det)), det[:, 0], color="black", lw=1.6)
                for g in goals:
                    ax.axhline(g[0], color="red", lw=0.8)
                ax.set_ylim(-1.05, 1.05)
            else:
                ax.plot(det[:, 0], det[:, 1], color="black", lw=1.6, marker="o", ms=3)
                ax.set_facecolor("#f4f4f4")
                _decorate(ax, goals)
                ax.set_xlim(-1.05, 1.05)
                ax.set_ylim(-1.05, 1.05)
            s = r["stochastic"]
            ax.set_title(
                f"{LABELS.get(policy, policy)} seed {r['seed']}: {s['distinct_goals']} goals\n"
                f"{'/'.join(map(str, s['goal_counts']))} of {s['episodes']}",
                fontsize=8,
            )
    for ax in axes.flat:
        if not ax.has_data():
            ax.axis("off")
    fig.suptitle(
        "Rollouts from the start state\n(blue: 20 stochastic; black: deterministic; counts: episodes per goal)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _learning_figure(groups: dict[str, list[dict[str, Any]]], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for policy, runs in groups.items():
        n = min(len(r["curve"]) for r in runs)
        x = np.array([p["timesteps"] for p in runs[0]["curve"][:n]])
        y = np.array([[p["mean_return"] for p in r["curve"][:n]] for r in runs])
        ax.plot(x, y.mean(axis=0), label=f"{LABELS.get(policy, policy)} ({len(runs)} seeds)")
        ax.fill_between(x, y.min(axis=0), y.max(axis=0), alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episode return per rollout")
    ax.set_title("Training return (mean over seeds; band: min-max)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(out: str | Path, env_id: str, timesteps: int, figures: str | Path = "docs/figures") -> dict[str, Any]:
    """Rebuild the markdown table, the JSON summary and the three figures from the records.

    :param out: the JSONL records
    :param env_id: which env's records
    :param timesteps: which budget's records
    :param figures: folder of the figures
    :return: the summary (as written to ``<out>.json``)
    :raises ValueError: when no record matches
    """
    out = Path(out)
    records = [r for r in load_records(out) if r["env_id"] == env_id and r["timesteps"] == timesteps]
    if not records:
        raise ValueError(f"no records for {env_id} at {timesteps} steps in {out}; run the experiment first")
    goals = GOALS_1D if "1D" in env_id else GOALS_2D
    summary = summarise(records)
    groups = _by_policy(records)
    figures = Path(figures)
    figures.mkdir(parents=True, exist_ok=True)
    _density_figure(groups, goals, figures / f"{out.stem}_density.png")
    _rollout_figure(groups, goals, figures / f"{out.stem}_rollouts.png")
    _learning_figure(groups, figures / f"{out.stem}_learning.png")
    out.with_suffix(".md").write_text(_markdown(records, summary, goals), encoding="utf-8")
    payload = {"env_id": env_id, "timesteps": timesteps, "goals": goals, "summary": summary}
    out.with_suffix(".json").write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")
    return payload
