"""Where the 5.2 learners' agents go: first goal, goals reached and where the agent sits at the end of training.

A diagnostic over :func:`sb3_pfpn.experiments.dpg_paper.standard_tasks.trace_run` (the same training loop and seeds
as :mod:`.standard_tasks`, no tests). Prints one markdown row per seed, and writes the
table with ``--out``. ``scripts/dpg_trace.py`` runs it too.

Example (the puddle world's bounded COPDAC-Q at its selected config)::

    python -m sb3_pfpn.experiments.dpg_paper trace --env sb3_pfpn/PuddleWorld-v0 --method copdac_q_bounded \\
        --config '{"alpha_theta": 0.01, "alpha_w": 1.0, "alpha_v": 1.0, "sigma_beta": 0.5}' \\
        --seeds 0 1 2 --steps 12000
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sb3_pfpn.benchmark.run import machine_info
from sb3_pfpn.experiments.dpg_paper.learners import LEARNERS
from sb3_pfpn.experiments.dpg_paper.standard_tasks import trace_run

__all__ = ["main"]


def _vec(values: list[float]) -> str:
    return "(" + ", ".join(f"{v:.3g}" for v in values) + ")"


def main(argv: list[str] | None = None) -> None:
    """Trace each seed, print (and write) the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True)
    parser.add_argument("--method", required=True, choices=sorted(LEARNERS))
    parser.add_argument("--config", required=True, help="the learner's config as JSON")
    parser.add_argument("--seeds", nargs="+", type=int, required=True)
    parser.add_argument("--steps", type=int, default=12_000)
    parser.add_argument("--window", type=int, default=2_000, help="the last steps summarised")
    parser.add_argument("--out", default=None, help="also write the markdown here")
    args = parser.parse_args(argv)
    try:
        config = json.loads(args.config)
    except json.JSONDecodeError as error:
        parser.error(f"--config is not JSON ({error}); e.g. '{{\"alpha_theta\": 0.01}}'")
    info = machine_info()
    lines = [
        f"# Trace: {args.method} on {args.env}, {args.steps} training steps, last {args.window} summarised",
        "",
        f"- command: `{info['command']}`; date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores",
        f"- config: {config}",
        "",
        "| seed | first goal (step) | goals | obs mean (last steps) | obs std | mean action | at a bound |",
        "|---|---|---|---|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    for seed in args.seeds:
        r = trace_run(args.method, args.env, config, seed, args.steps, args.window)
        row = (
            f"| {seed} | {r['first_terminal'] if r['first_terminal'] is not None else 'never'} | {r['terminals']} | "
            f"{_vec(r['obs_mean'])} | {_vec(r['obs_std'])} | {_vec(r['mu_mean'])} | {_vec(r['mu_at_bound'])} |"
        )
        print(row, flush=True)
        lines.append(row)
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
