"""Which deterministic action serves a trained PFPN policy best: the rules side by side on saved runs.

PFPN's deterministic action is, as in the reference, the mean of the highest-weight particle
(``deterministic_action="top"``): a coarse action while the particles are still wide and the
weights flat. This module re-evaluates the final models a benchmark grid saved
(``run_job(..., save_dir=...)``, :mod:`.ablations` ``--save-dir``) under each rule and
under the stochastic policy, on the same eval seeds, so the rules are compared on the very same
networks. Training does not depend on the rule.

Usage::

    records = evaluate_saved_runs("runs/ablation_quick", episodes=10)
    print(rules_table(records))

Command line (``main``; ``scripts/deterministic_rules.py`` runs it too): evaluates the runs not yet
in the results file, prints (and writes) the table. Example (the rule comparison of docs/results.md,
on the quick-tier ablation's models)::

    python -m sb3_pfpn.experiments.pfpn_claims deterministic_rules --save-dir runs/ablation_quick --episodes 10 \\
        --results benchmarks/results/ablations/deterministic_rules.jsonl \\
        --table benchmarks/results/ablations/deterministic_rules.md
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecNormalize

from sb3_pfpn.benchmark.grid import Job
from sb3_pfpn.benchmark.records import command_line
from sb3_pfpn.benchmark.report import display_label
from sb3_pfpn.benchmark.run import ALGO_CLASSES, _particle_head, check_env_id
from sb3_pfpn.common.particle_head import DETERMINISTIC_ACTIONS

__all__ = ["evaluate_run", "evaluate_saved_runs", "main", "rules_table"]

#: Seed offset of the evaluation env, as in the benchmark runner's evaluations (``seed + 10_000``).
EVAL_SEED_OFFSET = 10_000


def evaluate_run(run_dir: str | Path, episodes: int = 10) -> dict[str, Any]:
    """Evaluate one saved run under every deterministic rule and stochastically.

    :param run_dir: a folder with ``model.zip``, ``job.json`` (and ``vecnormalize.pkl`` when the
        job normalised), as ``run_job(save_dir=...)`` writes it
    :param episodes: episodes per rule; every rule sees the same eval-env seeds
    :return: ``{"run": name, "algo", "label", "env_id", "seed", "returns": {rule: [episode returns]}}``
        (rules ``top``, ``mean``, ``density`` and ``stochastic``) and, with a ``job.json``, the
        ``job`` and the ``settings`` it ran with
    :raises ValueError: when the folder is not a saved run or its policy is not a PFPN policy
    """
    run_dir = Path(run_dir)
    if not (run_dir / "model.zip").is_file():
        raise ValueError(
            f"{run_dir} is not a saved benchmark run (no model.zip); save runs with run_job(save_dir=...) "
            "or scripts/run_ablation.py --save-dir"
        )
    if (run_dir / "job.json").is_file():
        saved = json.loads((run_dir / "job.json").read_text(encoding="utf-8"))
        settings = saved.pop("settings", None)
        job = Job(**saved)
        # the label against today's defaults, from the settings the run had (saved with it since
        # they were written to job.json; before that, the job's settings today)
        settings = settings or job.settings()
        label = display_label({"job": job.to_dict(), "settings": settings, "label": job.label})
        algo, env_id, seed = job.algo, job.env_id, job.seed
        provenance: dict[str, Any] = {"job": job.to_dict(), "settings": settings}
    else:  # saved before job.json was written: <algo>_<label>_<env>_seed<k>_<hash>
        parts = run_dir.name.split("_")
        if len(parts) < 5 or parts[0] not in ALGO_CLASSES or not parts[-2].startswith("seed"):
            raise ValueError(f"{run_dir}: no job.json and the name is not <algo>_<label>_<env>_seed<k>_<hash>")
        algo, label, env_id, seed = parts[0], "_".join(parts[1:-3]), parts[-3], int(parts[-2].removeprefix("seed"))
        provenance = {}
    check_env_id(env_id)
    model: BaseAlgorithm = ALGO_CLASSES[algo].load(run_dir / "model.zip", device="cpu")
    head = _particle_head(model)
    if head is None:
        raise ValueError(f"{run_dir}: its policy has no particle head; the rules apply to PFPN policies only")
    returns: dict[str, list[float]] = {}
    for rule in (*DETERMINISTIC_ACTIONS, "stochastic"):
        env = make_vec_env(env_id, n_envs=1, seed=seed + EVAL_SEED_OFFSET)
        if (run_dir / "vecnormalize.pkl").exists():
            env = VecNormalize.load(str(run_dir / "vecnormalize.pkl"), env)
            env.training, env.norm_reward = False, False
        if rule != "stochastic":
            head.deterministic_action = rule
        episode_returns, _ = evaluate_policy(
            model, env, n_eval_episodes=episodes, deterministic=rule != "stochastic", return_episode_rewards=True
        )
        returns[rule] = [float(r) for r in episode_returns]  # type: ignore[union-attr]
        env.close()
    return {
        "run": run_dir.name,
        "algo": algo,
        "label": label,
        "env_id": env_id,
        "seed": seed,
        "returns": returns,
        **provenance,
    }


def evaluate_saved_runs(
    save_dir: str | Path, episodes: int = 10, results: str | Path | None = None, match: str = ""
) -> list[dict[str, Any]]:
    """:func:`evaluate_run` for every saved PFPN run under ``save_dir`` (resumable through ``results``).

    :param save_dir: the grid's save folder
    :param episodes: episodes per rule
    :param results: JSONL file; runs already in it are skipped, new ones appended as they finish
    :param match: only PFPN run folders whose name also contains this (an env id, a label)
    :return: every record (earlier ones from ``results`` included)
    """
    done: dict[str, dict[str, Any]] = {}
    if results is not None and Path(results).exists():
        for line in Path(results).read_text(encoding="utf-8").splitlines():
            if line.strip():
                record = json.loads(line)
                done[record["run"]] = record
    runs = sorted(p for p in Path(save_dir).iterdir() if (p / "model.zip").is_file() and "_pfpn" in p.name and match in p.name)
    for run_dir in runs:
        if run_dir.name in done:
            continue
        record = evaluate_run(run_dir, episodes)
        done[run_dir.name] = record
        if results is not None:
            with Path(results).open("a", encoding="utf-8") as f:
                f.write(json.dumps(record) + "\n")
    return [done[name] for name in sorted(done)]


def rules_table(records: list[dict[str, Any]]) -> str:
    """A markdown table per (env, label): the median over seeds of each rule's mean return and,
    for every rule other than the reference's ``top``, the per-seed difference to ``top``
    (median, and in how many seeds it is positive). Rules missing from some record of a group
    (evaluated before that rule existed) are left out of that group's row."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in records:  # grouped by what the runs ran with, against today's defaults, when known
        groups[(r["env_id"], display_label(r) if "settings" in r else r["label"])].append(r)
    rules = [*DETERMINISTIC_ACTIONS, "stochastic"]
    others = [rule for rule in rules if rule != "top"]
    lines = [
        "| env | policy | seeds | "
        + " | ".join(("top (reference)", *others))
        + " | "
        + " | ".join(f"{rule} - top: median, seeds > 0" for rule in others)
        + " |",
        "|---|---|---|" + "---|" * (len(rules) + len(others)),
    ]
    for (env_id, label), rs in sorted(groups.items()):
        score = {
            rule: np.array([np.mean(r["returns"][rule]) for r in rs])
            for rule in rules
            if all(rule in r["returns"] for r in rs)
        }
        cells = [f"{np.median(score[rule]):.1f}" if rule in score else "-" for rule in rules]
        for rule in others:
            if rule in score:
                diff = score[rule] - score["top"]
                cells.append(f"{np.median(diff):+.1f}, {int((diff > 0).sum())}/{len(rs)}")
            else:
                cells.append("-")
        lines.append(f"| {env_id} | {label} | {len(rs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Parse the flags, evaluate the runs not yet in the results file, write the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--save-dir", required=True, help="the grid's --save-dir")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per rule and run")
    parser.add_argument("--results", required=True, help="JSONL file (resumable)")
    parser.add_argument("--table", default=None, help="write the markdown table here too")
    parser.add_argument("--match", default="", help="only PFPN run folders whose name also contains this")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    records = evaluate_saved_runs(args.save_dir, args.episodes, args.results, match=args.match)
    table = rules_table(records)
    print(table)
    if args.table:
        header = (
            f"# Deterministic rules on saved PFPN runs\n\nCommand: `{command_line()}`, "
            f"{dt.date.today().isoformat()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}. "
            f"{args.episodes} episodes per rule and run, eval env seeded `seed + 10000` for every rule. "
            "`top`: the highest-weight particle's mean (reference); `mean`: the weight-averaged particle action; "
            "`density`: the particle mean of highest mixture density.\n\n"
        )
        Path(args.table).write_text(header + table + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
