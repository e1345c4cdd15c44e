"""Updates per second of DPG's incremental mode, linear (tile-coded) and MLP actors.

The measurement lives in :mod:`sb3_pfpn.experiments.cost.dpg_updates` (see its docstring). Writes
``<out>/<name>.json`` and ``<name>.md``; with ``--baseline old.json`` the table sets each row
next to the stored baseline's (same machine and date required for a fair ratio: both files
name their machine, date and load average).

Example::

    python scripts/bench_dpg_updates.py --updates 2000 \\
        --baseline benchmarks/results/dpg_updates/dpg_updates_baseline_rerun.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from sb3_pfpn.benchmark.run import machine_info
from sb3_pfpn.experiments.cost.dpg_updates import CONFIGS, bench


def main() -> None:
    """Benchmark every configuration and variant, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=2000)
    parser.add_argument("--out-dir", default="benchmarks/results/dpg_updates")
    parser.add_argument("--name", default="dpg_updates", help="output file stem")
    parser.add_argument("--baseline", default=None, help="a JSON written by this script, shown side by side")
    args = parser.parse_args()
    info = {**machine_info(), "loadavg_before": os.getloadavg()}
    rows = []
    for name, config in CONFIGS.items():
        for variant in ("copdac_q", "copdac_gq"):
            row = {"config": name, "variant": variant, **bench(config, variant, args.updates)}
            rows.append(row)
            print(row, flush=True)
    info["loadavg_after"] = os.getloadavg()
    base: dict[tuple[str, str], dict[str, Any]] = {}
    base_info: dict[str, Any] = {}
    if args.baseline:
        stored = json.loads(Path(args.baseline).read_text(encoding="utf-8"))
        base_info, base = stored["machine"], {(r["config"], r["variant"]): r for r in stored["rows"]}
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.name}.json").write_text(json.dumps({"machine": info, "rows": rows}, indent=1), encoding="utf-8")
    load = f"load average (1, 5, 15 min) {info['loadavg_before']} before, {info['loadavg_after']} after"
    lines = [
        "# DPG incremental updates per second",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores (shared), "
        f"torch.set_num_threads(1); sb3_pfpn {info['sb3_pfpn']}, torch {info['torch']}; {load}",
        f"- update: median over {args.updates} single-transition `DPG._update` calls; learn(): 1000 env steps with one "
        "update each; learn updates/s = 1 / (1/learn - 1/collect), collect = learn() with no update",
    ]
    if base_info:
        lines.append(
            f"- baseline `{args.baseline}`: {base_info['date']}, {base_info['cpu_model']}, "
            f"load {base_info.get('loadavg_before')}; ratios are new / baseline"
        )
    header = "| actor | variant | n | updates/s (median) | learn() env steps/s | learn updates/s |"
    header += " baseline updates/s, learn updates/s | ratio update, learn |" if base else ""
    lines += ["", header, "|---" * (6 + 2 * bool(base)) + "|"]
    for r in rows:
        line = (
            f"| {r['config']} | {r['variant']} | {r['n_actor_params']} | {1 / r['update_s_median']:.0f} "
            f"| {r['learn_steps_per_s']:.0f} | {r['learn_updates_per_s']:.0f} |"
        )
        b = base.get((r["config"], r["variant"]))
        if b:
            u_old, l_old = 1 / b["update_s_median"], b["learn_updates_per_s"]
            line += (
                f" {u_old:.0f}, {l_old:.0f} | {(1 / r['update_s_median']) / u_old:.1f}x, "
                f"{r['learn_updates_per_s'] / l_old:.1f}x |"
            )
        lines.append(line)
    (out / f"{args.name}.md").write_text("\n".join([*lines, ""]), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
