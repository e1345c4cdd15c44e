"""Run a PFPN ablation grid: the benchmark's jobs with extra policy kwargs, records in the runner's format.

The jobs are the benchmark runner's (``sb3_pfpn.benchmark``: same settings, same records, same
report); ``--policy-kwargs`` adds knobs such as ``{"logits_gain": 1.0}`` to every job, which then
get their own label (``pfpn10[logits_gain=1.0]``) and key. Finished jobs are skipped.

``--n-particles 5 10 35`` crosses particle counts with the variants, unless a variant names its
own (``'{"n_particles": 35}'``, which sets the job's particle count, not a policy kwarg); families other than PFPN
(``--policies gaussian pfpn``) run once per seed, with their defaults. ``--eval-stochastic``
evaluates the stochastic policy as well as the deterministic one at every eval point. The report: :mod:`.ablation_report`;
``scripts/run_ablation.py`` runs this too.

Example (the logits-gain A/B of the quick tier: SB3's 0.01 against the reference's 1.0)::

    python -m sb3_pfpn.experiments.pfpn_claims ablations --envs Pendulum-v1 --seeds 0 1 2 --timesteps 100000 \\
        --policy-kwargs '{}' '{"logits_gain": 1.0}' --results benchmarks/results/ablations/ablation_logits_gain.jsonl
    python -m sb3_pfpn.benchmark report --results benchmarks/results/ablations/ablation_logits_gain.jsonl
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp

from sb3_pfpn.benchmark.grid import Job, expand_grid
from sb3_pfpn.benchmark.run import append_record, build_model, check_env_id, load_records, run_job

__all__ = ["main"]


def _run(job_and_dir: tuple[Job, str | None]) -> dict:
    job, save_dir = job_and_dir
    return run_job(job, save_dir=save_dir)


def main(argv: list[str] | None = None) -> None:
    """Parse the flags, run the missing jobs in worker processes, append each record as it arrives."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--policies", nargs="+", default=["pfpn"])
    parser.add_argument("--envs", nargs="+", required=True)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=300_000)
    parser.add_argument("--eval-freq", type=int, default=20_000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--n-particles", type=int, nargs="+", default=[10], help="PFPN particle counts (each a variant)")
    parser.add_argument(
        "--eval-stochastic", action="store_true", help="evaluate the stochastic policy too at every eval point"
    )
    parser.add_argument(
        "--policy-kwargs",
        type=json.loads,
        nargs="+",
        default=[{}],
        help="one JSON dict per variant, added to its jobs' policy kwargs ({} = the family's defaults)",
    )
    parser.add_argument("--results", required=True)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--save-dir", default=None, help="save every final model (and VecNormalize) under this folder")
    args = parser.parse_args(argv)
    for env_id in args.envs:
        check_env_id(env_id)
    for variant in args.policy_kwargs:
        if not isinstance(variant, dict):
            parser.error(f"--policy-kwargs takes JSON objects, got {variant!r}")
    common = {"eval_freq": args.eval_freq, "eval_episodes": args.eval_episodes, "eval_stochastic": args.eval_stochastic}
    others = [p for p in args.policies if p != "pfpn"]
    jobs = []
    for seed in args.seeds:  # seeds outermost: early seeds of every variant finish first
        if others:  # other families run once per seed, with their defaults
            jobs += expand_grid([args.algo], others, args.envs, [seed], args.timesteps, **common)
        if "pfpn" in args.policies:
            for variant in args.policy_kwargs:
                # a variant may set its own particle count: {"n_particles": 35}
                counts = [variant["n_particles"]] if "n_particles" in variant else args.n_particles
                knobs = {k: v for k, v in variant.items() if k != "n_particles"}
                for n_particles in counts:
                    jobs += expand_grid(
                        [args.algo],
                        ["pfpn"],
                        args.envs,
                        [seed],
                        args.timesteps,
                        n_particles=n_particles,
                        policy_kwargs=knobs,
                        **common,
                    )
    for variant in args.policy_kwargs if "pfpn" in args.policies else []:
        # a misspelled knob fails here, before any worker starts
        knobs = {k: v for k, v in variant.items() if k != "n_particles"}
        model, eval_env = build_model(next(j for j in jobs if j.family == "pfpn" and j.policy_kwargs == knobs))
        model.get_env().close()  # type: ignore[union-attr]
        eval_env.close()
    done = {r.get("key") for r in load_records(args.results)}
    todo = [j for j in jobs if j.key not in done]
    print(f"{len(todo)} of {len(jobs)} jobs to run", flush=True)
    with mp.get_context("spawn").Pool(args.workers, maxtasksperchild=1) as pool:
        for record in pool.imap_unordered(_run, [(job, args.save_dir) for job in todo]):
            append_record(args.results, record)
            print(
                f"{record['key']}: final {record['final_return']:.1f} AUC {record['auc']:.1f} ({record['wall_s']:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
