"""PFPN's cost against the Gaussian as m (action dimensions) x n (particles) grows, with peak memory.

Thin command line over :func:`sb3_pfpn.experiments.cost.scaling.scaling_table` (PPO, the reference's Bullet settings,
a synthetic env whose step is nearly free, so the ratio is the policies' alone). Writes
``<out>/scaling_ppo.json`` (every run, machine, command) and ``<out>/scaling_ppo.md``.

Example::

    python scripts/bench_scaling.py --action-dims 6 17 30 --particles 10 35 100 200 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sb3_pfpn.benchmark.run import machine_info
from sb3_pfpn.experiments.cost.scaling import scaling_table


def main() -> None:
    """Parse the flags, run the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--action-dims", nargs="+", type=int, default=[6, 17, 30])
    parser.add_argument("--particles", nargs="+", type=int, default=[10, 35, 100, 200])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--timesteps", type=int, default=4096)
    parser.add_argument("--warmup", type=int, default=2048)
    parser.add_argument("--out-dir", default="benchmarks/results/cost")
    args = parser.parse_args()
    runs, rows = scaling_table(args.action_dims, args.particles, args.repeats, args.timesteps, args.warmup)
    info = machine_info()
    info["command"] = "python " + " ".join(sys.argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling_ppo.json").write_text(
        json.dumps({"machine": info, "settings": vars(args), "summary": rows, "runs": runs}, indent=1)
    )
    loads = [r["loadavg_1min"] for r in runs]
    lines = [
        "# PPO cost scaling: PFPN vs Gaussian by action dimensions m and particles n",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores; torch.set_num_threads(1)",
        f"- protocol: {args.repeats} alternated rounds, each run a fresh process: {args.warmup} untimed steps, then "
        f"`learn({args.timesteps})` timed; PPO with the reference's Bullet settings, [256, 256] ReLU, one synthetic env "
        "(random observations, step nearly free: the ratio is the policies' alone, a worst case)",
        f"- 1-min load average after the runs: {min(loads):.2f}-{max(loads):.2f} (about 1 = this process alone)",
        "",
        "| m | config | m x n | steps/s median | PFPN/Gaussian (wall) | PFPN/Gaussian (CPU time) "
        "| head parameters | peak RSS MiB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        mn = "-" if r["n_particles"] is None else str(r["m"] * r["n_particles"])
        lines.append(
            f"| {r['m']} | {r['config']} | {mn} | {r['median_steps_per_s']:.0f} | {r['ratio_wall']:.2f} "
            f"| {r['ratio_cpu']:.2f} | {r['head_params']} | {r['peak_rss_mib']:.0f} |"
        )
    (out / "scaling_ppo.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
