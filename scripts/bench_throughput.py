"""``learn()`` throughput and ``predict()`` latency: SB3's Gaussian ``MlpPolicy`` vs ``PFPNMlpPolicy``.

The cost tier (docs/guide/benchmark.md, 'The tiers'). A thin command line over
:func:`~sb3_pfpn.experiments.cost.throughput.bench_env` (the protocols are described there).
``--algo`` picks PPO, SAC or TD3; round ``r`` runs every config (Gaussian, PFPN n=10, 35, 100,
...) once with seed ``--seed + r``; ``--block-steps K`` interleaves the configs of a round in
``learn(K)`` blocks so every config sees the same phases of a shared machine. Results:
``<out>/throughput_<algo>_<env>.json`` (every raw timing, machine, versions, command) and
``<out>/throughput_<algo>_<env>.md`` (table).

Examples::

    python scripts/bench_throughput.py --env HalfCheetahBulletEnv-v0 HumanoidBulletEnv-v0 --particles 10 35 100
    python scripts/bench_throughput.py --algo sac --particles 10 --timesteps 1500 --warmup 400
    python scripts/bench_throughput.py --algo sac --particles 10 --timesteps 3000 --warmup 400 --block-steps 100
"""

from __future__ import annotations

import argparse

import torch as th

from sb3_pfpn.experiments.cost.throughput import ALGOS, BenchSettings, bench_env


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line flags."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=sorted(ALGOS), default="ppo", help="algorithm")
    parser.add_argument(
        "--env", nargs="+", default=["HalfCheetahBulletEnv-v0"], help="env ids, benchmarked one after the other"
    )
    parser.add_argument("--particles", nargs="+", type=int, default=[10, 35, 100], help="PFPN n_particles values")
    parser.add_argument("--repeats", type=int, default=3, help="alternated rounds (runs per config)")
    parser.add_argument("--timesteps", type=int, default=8192, help="timed learn() steps per run")
    parser.add_argument("--warmup", type=int, default=2048, help="untimed learn() steps before the timed part")
    parser.add_argument("--predict-calls", type=int, default=1000, help="predict() calls timed per run and mode")
    parser.add_argument("--seed", type=int, default=0, help="seed of round 0 (round r uses seed + r)")
    parser.add_argument(
        "--block-steps", type=int, default=None, help="interleave the configs of a round in learn() blocks of this many steps"
    )
    parser.add_argument(
        "--flush-denormal", action="store_true", help="torch.set_flush_denormal(True) for the benchmark (x86 CPUs)"
    )
    parser.add_argument("--out-dir", default="benchmarks/results/cost", help="where the JSON and markdown go")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Benchmark every requested env."""
    args = parse_args(argv)
    settings = BenchSettings(
        algo=args.algo,
        particles=tuple(args.particles),
        repeats=args.repeats,
        timesteps=args.timesteps,
        warmup=args.warmup,
        predict_calls=args.predict_calls,
        seed=args.seed,
        block_steps=args.block_steps,
        flush_denormal=args.flush_denormal,
    )
    th.set_num_threads(1)
    for env_id in args.env:
        bench_env(env_id, settings, args.out_dir)


if __name__ == "__main__":
    main()
