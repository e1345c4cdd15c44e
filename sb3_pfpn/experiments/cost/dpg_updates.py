"""Update throughput of DPG's incremental mode, linear (tile-coded) and MLP actors.

Two numbers per configuration, both in one process with ``torch.set_num_threads(1)``:

- ``update_s_median``: median wall time of one ``DPG._update`` on one stored transition
  (the update alone: features, actor forward, compatible terms, critic and actor steps);
- ``learn_steps_per_s`` and ``collect_steps_per_s``: ``learn()`` throughput with one update per
  env step, and with no update at all (``learning_starts`` past the budget). Their difference
  gives ``learn_updates_per_s = 1 / (1/learn - 1/collect)``, the rate of everything ``learn()``
  adds per update (``train()``, ``set_training_mode``, the buffer reads).

The step sizes are tiny (``1e-6``) so the repeated update of one transition cannot diverge;
the work per update does not depend on their values.

Command line (``main``; ``scripts/bench_dpg_updates.py`` runs it too): writes ``<out>/<name>.json``
and ``<name>.md``; with ``--baseline old.json`` the table sets each row next to the stored
baseline's (same machine and date required for a fair ratio: both files name their machine, date
and load average). Example::

    python -m sb3_pfpn.experiments.cost dpg_updates --updates 2000 \\
        --baseline benchmarks/results/dpg_updates/dpg_updates_baseline_rerun.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import torch as th

from sb3_pfpn.benchmark.run import machine_info
from sb3_pfpn.common.features import TileCoding
from sb3_pfpn.dpg.dpg import DPG

__all__ = ["CONFIGS", "bench", "main"]

CONFIGS: dict[str, dict[str, Any]] = {
    "linear, tile coding 8x8x8 (MountainCarContinuous-v0)": dict(
        policy="LinearPolicy",
        env="MountainCarContinuous-v0",
        policy_kwargs=dict(features_extractor_class=TileCoding, features_extractor_kwargs=dict(n_tilings=8, n_tiles=8)),
    ),
    "MLP [64, 64] actor and baseline (Pendulum-v1)": dict(
        policy="MlpPolicy", env="Pendulum-v1", policy_kwargs=dict(net_arch=[64, 64], value_net_arch=[64, 64])
    ),
}
TINY: dict[str, Any] = dict(alpha_theta=1e-6, alpha_w=1e-6, alpha_v=1e-6, alpha_u=1e-6)


def bench(config: dict[str, Any], variant: str, updates: int, steps: int = 1000) -> dict[str, Any]:
    """Seconds per incremental update and ``learn()`` steps/s of one configuration.

    :param config: ``policy``, ``env`` and ``policy_kwargs`` of a :class:`DPG`
    :param variant: ``"copdac_q"`` or ``"copdac_gq"``
    :param updates: single-transition updates timed for the median
    :param steps: env steps of each ``learn()`` timing
    :return: ``n_actor_params``, ``update_s_median``, ``learn_steps_per_s``, ``collect_steps_per_s``,
        ``learn_updates_per_s``
    """
    th.set_num_threads(1)

    def make(**kwargs: Any) -> DPG:
        return DPG(
            config["policy"], config["env"], policy_kwargs=config["policy_kwargs"], variant=variant, seed=0, device="cpu",
            **TINY, **kwargs,
        )  # fmt: skip

    model = make()
    model.learn(200)  # fills the buffer; warm-up
    batch = model.replay_buffer.sample(1)
    alphas = {k: float(fn(1.0)) for k, fn in model._alpha_fns.items()}
    model.policy.set_training_mode(True)
    times = []
    for _ in range(updates):
        start = time.perf_counter()
        model._update(batch, alphas)
        times.append(time.perf_counter() - start)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    learn_sps = steps / (time.perf_counter() - start)
    collector = make(learning_starts=10 * steps)
    collector.learn(200)
    start = time.perf_counter()
    collector.learn(steps, reset_num_timesteps=False)
    collect_sps = steps / (time.perf_counter() - start)
    per_update = 1 / learn_sps - 1 / collect_sps
    return {
        "n_actor_params": model.policy.n_actor_params,
        "update_s_median": statistics.median(times),
        "learn_steps_per_s": learn_sps,
        "collect_steps_per_s": collect_sps,
        "learn_updates_per_s": 1 / per_update if per_update > 0 else float("inf"),
    }


def main(argv: list[str] | None = None) -> None:
    """Benchmark every configuration and variant, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=2000)
    parser.add_argument("--out-dir", default="benchmarks/results/dpg_updates")
    parser.add_argument("--name", default="dpg_updates", help="output file stem")
    parser.add_argument("--baseline", default=None, help="a JSON written by this script, shown side by side")
    args = parser.parse_args(argv)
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
