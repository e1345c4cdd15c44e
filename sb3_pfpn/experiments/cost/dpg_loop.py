"""DPG's whole incremental learning loop against MushroomRL's ``COPDAC_Q``, side by side.

The paper's incremental setting: one env step, one COPDAC-Q update, a linear actor and baseline
on one tile coding (10 tilings of 10 x 10 tiles over the state box), a Gaussian behaviour policy
of std 0.1 (torque units), MushroomRL's example step sizes (``alpha_theta = 5e-3 / 10``,
``alpha_w = alpha_v = 0.5 / 10`` on binary tiles), on the DPG paper's pendulum
(``sb3_pfpn/InvertedPendulumSwingUp-v0``, 5000-step episodes). What is timed: env steps per
second of the whole loop -- ``DPG.learn`` here (with ``lean_loop=True``, and SB3's generic loop,
``lean_loop=False``), ``Core.learn(n_steps_per_fit=1)`` there -- after a warm-up, each
measurement in a fresh process, the libraries alternating, medians over ``--repeats``.

MushroomRL 1.10.2 pins NumPy 1.24 and torch 2.5, so it runs from its own virtualenv
(``--mushroom-python``); :mod:`.mushroom_copdac` is its side. It drives the same gymnasium
environment through a thin adapter (``env=port``), and its own ``InvertedPendulum``
(``scipy.integrate.odeint``, ``env=own``) as a reference row.

Command line (the results page's table)::

    python -m sb3_pfpn.experiments.cost.dpg_loop --mushroom-python ../mushroom-venv/bin/python \\
        --steps 20000 --repeats 5 --out benchmarks/results/dpg_loop/dpg_loop.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["ENV_ID", "run_ours", "summarize"]

ENV_ID = "sb3_pfpn/InvertedPendulumSwingUp-v0"
N_TILINGS, N_TILES = 10, 10


def run_ours(lean: bool, steps: int, warmup: int, seed: int) -> dict[str, Any]:
    """Env steps per second of ``DPG.learn`` on the pendulum (one update per step), in this process."""
    import gymnasium as gym
    import numpy as np
    import stable_baselines3
    import torch as th
    from stable_baselines3.common.noise import NormalActionNoise

    import sb3_pfpn
    from sb3_pfpn.dpg import DPG

    th.set_num_threads(1)
    env = gym.make(ENV_ID)
    half_range = float(env.action_space.high[0])  # type: ignore[attr-defined]
    model = DPG(
        "LinearPolicy",
        env,
        alpha_theta=5e-3 / N_TILINGS,
        alpha_w=0.5 / N_TILINGS,
        alpha_v=0.5 / N_TILINGS,
        gamma=0.99,
        normalize_critic_step=False,  # the paper's update, as MushroomRL's
        action_noise=NormalActionNoise(np.zeros(1), 0.1 / half_range * np.ones(1)),  # std 0.1 torque, scaled units
        lean_loop=lean,
        seed=seed,
        device="cpu",
        policy_kwargs=dict(
            bounded_actor=False,  # MushroomRL's linear actor: unbounded, no bias
            actor_bias=False,
            features_extractor_class="TileCoding",
            features_extractor_kwargs=dict(n_tilings=N_TILINGS, n_tiles=N_TILES, normalize=False),
        ),
    )
    model.learn(warmup)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - start
    assert model._n_updates == warmup + steps
    return {
        "library": "sb3_pfpn",
        "version": sb3_pfpn.__version__,
        "sb3": stable_baselines3.__version__,
        "numpy": np.__version__,
        "torch": th.__version__,
        "loop": "lean" if lean else "generic",
        "env": "port",
        "steps": steps,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "n_features": model.policy.actor.features_extractor.features_dim,
        "theta_norm": float(th.cat([p.detach().reshape(-1) for p in model.policy.actor_params]).norm()),
    }


def _measure(kind: str, args: argparse.Namespace, seed: int) -> dict[str, Any]:
    """One measurement in a fresh process: ``ours-lean``, ``ours-generic``, ``mushroom-port``, ``mushroom-own``."""
    if kind.startswith("ours"):
        cmd = [sys.executable, "-m", "sb3_pfpn.experiments.cost.dpg_loop", "--worker", kind]
        python = sys.executable
    else:
        python = args.mushroom_python
        cmd = [python, str(Path(__file__).with_name("mushroom_copdac.py")), "--env", kind.split("-")[1]]
    cmd += ["--steps", str(args.steps), "--warmup", str(args.warmup), "--seed", str(seed)]
    if python is None:
        raise SystemExit("--mushroom-python is required: the interpreter of a virtualenv with mushroom-rl==1.10.2")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout
    return json.loads(out.strip().splitlines()[-1])


def summarize(records: list[dict[str, Any]]) -> list[str]:
    """Markdown table: median env steps/s per loop and the ``ours / MushroomRL`` ratio on the same env."""
    by: dict[str, list[float]] = {}
    for r in records:
        key = f"{r['library']}-{r.get('loop', r['env'])}"
        by.setdefault(key, []).append(r["steps_per_s"])
    med = {k: statistics.median(v) for k, v in by.items()}
    theirs = med.get("mushroom_rl-port")
    lines = [
        "| loop | env | runs | env steps/s, median [min, max] | ours / MushroomRL |",
        "|---|---|---|---|---|",
    ]
    ours_v = next(
        (f"sb3_pfpn {r.get('version', '?')} (SB3 {r.get('sb3', '?')})" for r in records if r["library"] == "sb3_pfpn"),
        "sb3_pfpn",
    )
    theirs_v = next((f"MushroomRL {r.get('version', '?')}" for r in records if r["library"] == "mushroom_rl"), "MushroomRL")
    names = {
        "sb3_pfpn-lean": (f"{ours_v} `DPG.learn`, lean loop (default)", "port"),
        "sb3_pfpn-generic": (f"{ours_v} `DPG.learn`, SB3's generic loop (`lean_loop=False`)", "port"),
        "mushroom_rl-port": (f"{theirs_v} `Core.learn`, `COPDAC_Q`", "port"),
        "mushroom_rl-own": (f"{theirs_v} `Core.learn`, `COPDAC_Q`, its own `InvertedPendulum` (odeint)", "own"),
    }
    for key, (label, env) in names.items():
        if key not in by:
            continue
        values = by[key]
        ratio = f"{med[key] / theirs:.2f}" if theirs and key.startswith("sb3_pfpn") else "-"
        env_label = "the gymnasium port" if env == "port" else "MushroomRL's own"
        lines.append(
            f"| {label} | {env_label} | {len(values)} | {med[key]:.0f} [{min(values):.0f}, {max(values):.0f}] | {ratio} |"
        )
    return lines


def main(argv: list[str] | None = None) -> None:
    """Alternate the loops ``--repeats`` times, write the records and print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--mushroom-python", default=None, help="python of a virtualenv with mushroom-rl==1.10.2")
    parser.add_argument("--steps", type=int, default=20_000, help="timed env steps per measurement")
    parser.add_argument("--warmup", type=int, default=1_000, help="untimed env steps before (same process)")
    parser.add_argument("--repeats", type=int, default=5)
    kinds = ["ours-lean", "mushroom-port", "ours-generic", "mushroom-own"]
    parser.add_argument("--kinds", nargs="+", choices=kinds, default=kinds, help="loops to time, in this order per repeat")
    parser.add_argument("--out", default="benchmarks/results/dpg_loop/dpg_loop.json")
    parser.add_argument("--worker", choices=["ours-lean", "ours-generic"], help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--report", action="store_true", help="print the table of --out and run nothing")
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(run_ours(args.worker == "ours-lean", args.steps, args.warmup, args.seed)))
        return
    out = Path(args.out)
    if args.report:
        print(_write_markdown(out, json.loads(out.read_text())))
        return
    from sb3_pfpn.benchmark.run import machine_info

    load_before = os.getloadavg()
    records = []
    for repeat in range(args.repeats):
        for kind in args.kinds:
            record = _measure(kind, args, seed=repeat)
            records.append(record)
            print(f"{kind:14s} repeat {repeat}: {record['steps_per_s']:.0f} env steps/s", flush=True)
    result: dict[str, Any] = {
        "command": "python -m sb3_pfpn.experiments.cost.dpg_loop " + " ".join(sys.argv[1:] if argv is None else argv),
        "machine": machine_info(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "records": records,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    print(f"load average before {load_before}, after {result['load_average_after']}")
    print(_write_markdown(out, result))


def _write_markdown(out: Path, result: dict[str, Any]) -> str:
    """Write ``out`` with suffix ``.md``: the command, the machine, the load average and the table; return the table."""
    table = "\n".join(summarize(result["records"]))
    before, after = result["load_average_before"], result["load_average_after"]
    out.with_suffix(".md").write_text(
        f"- command: `{result['command']}`\n- machine: {result['machine'].get('cpu_model', '?')}, "
        f"{result['machine'].get('date', '?')}; load average before {before[0]:.2f}, after {after[0]:.2f}\n\n{table}\n",
        encoding="utf-8",
    )
    return table


if __name__ == "__main__":
    main()
