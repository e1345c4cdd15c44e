"""Updates per second of DPG's incremental mode, linear (tile-coded) and MLP actors.

Times ``DPG.train`` on single transitions (the incremental update: one jvp, one vjp, the
baseline gradient), median over ``--updates`` updates after a warm-up, and the whole
``learn()`` throughput (env steps/s, one update per step). One process,
``torch.set_num_threads(1)``. Writes ``<out>/dpg_updates.json`` and ``dpg_updates.md``.

Example::

    python scripts/bench_dpg_updates.py --updates 2000
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import torch as th
from bench_throughput import machine_info

from sb3_pfpn import DPG, TileCoding

CONFIGS: dict[str, dict[str, Any]] = {
    "linear, tile coding 8x8x8 (MountainCarContinuous-v0)": dict(
        policy="LinearPolicy",
        env="MountainCarContinuous-v0",
        policy_kwargs=dict(features_extractor_class=TileCoding, features_extractor_kwargs=dict(n_tilings=8, n_tiles=8)),
    ),
    "MLP [64, 64] actor and baseline (Pendulum-v1)": dict(policy="MlpPolicy", env="Pendulum-v1", policy_kwargs={}),
}


def bench(config: dict[str, Any], variant: str, updates: int) -> dict[str, Any]:
    """Median seconds per incremental update and learn() steps/s for one configuration."""
    model = DPG(config["policy"], config["env"], policy_kwargs=config["policy_kwargs"], variant=variant, seed=0, device="cpu")
    model.learn(200)  # fills the buffer; warm-up
    batch = model.replay_buffer.sample(1)
    alphas = {k: float(fn(1.0)) for k, fn in model._alpha_fns.items()}
    times = []
    for _ in range(updates):
        start = time.perf_counter()
        model._update(batch, alphas)
        times.append(time.perf_counter() - start)
    start = time.perf_counter()
    model.learn(1000, reset_num_timesteps=False)
    learn_sps = 1000 / (time.perf_counter() - start)
    return {
        "n_actor_params": model.policy.n_actor_params,
        "update_s_median": statistics.median(times),
        "learn_steps_per_s": learn_sps,
    }


def main() -> None:
    """Benchmark every configuration and variant, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=2000)
    parser.add_argument("--out-dir", default="benchmarks/results")
    args = parser.parse_args()
    th.set_num_threads(1)
    info = machine_info()
    rows = []
    for name, config in CONFIGS.items():
        for variant in ("copdac_q", "copdac_gq"):
            row = {"config": name, "variant": variant, **bench(config, variant, args.updates)}
            rows.append(row)
            print(row, flush=True)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "dpg_updates.json").write_text(json.dumps({"machine": info, "rows": rows}, indent=1), encoding="utf-8")
    lines = [
        "# DPG incremental updates per second",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores, torch.set_num_threads(1); "
        f"sb3_pfpn {info['sb3_pfpn']}, torch {info['torch']}",
        f"- median over {args.updates} single-transition updates; learn(): 1000 env steps with one update each",
        "",
        "| actor | variant | n (actor params) | updates/s (median) | learn() env steps/s |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['config']} | {r['variant']} | {r['n_actor_params']} | {1 / r['update_s_median']:.0f} "
            f"| {r['learn_steps_per_s']:.0f} |"
        )
    (out / "dpg_updates.md").write_text("\n".join([*lines, ""]), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
