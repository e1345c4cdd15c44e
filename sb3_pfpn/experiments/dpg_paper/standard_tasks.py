"""The DPG paper's section 5.2 protocol: COPDAC-Q vs SAC vs OffPAC on tile-coded linear features.

Each job trains one :mod:`sb3_pfpn.experiments.dpg_paper.learners` learner (the package's COPDAC-Q twin, SAC,
OffPAC) on one task with periodic tests of the mean policy; episodes are cut at 5000 steps,
gamma is 0.99 (0.999 for the puddle world), the stochastic policies' std starts at half the
legal range. Step sizes: each method's grid is run on the selection seeds, the best config (mean
AUC of the test curve) is rerun on separate report seeds. :func:`best_config` and
:func:`summary_rows` implement that rule.

Command line (``main``; ``scripts/dpg_standard_tasks.py`` runs it too): phase 1 runs every config of
each method's grid on the ``--select-seeds``; phase 2 reruns each (env, method)'s best config (mean
AUC of the test curve) on the ``--report-seeds``. Every finished run is appended to
``<out>/<name>.jsonl`` (a rerun skips jobs already there); ``<name>.md`` and one ``<name>_<env>.png``
per task (mean test return of the report seeds with a 95% confidence band, like the paper's Figure 2)
are rebuilt from the records. Where the agents go: ``trace``.

Example (the committed, reduced run)::

    python -m sb3_pfpn.experiments.dpg_paper standard_tasks --steps 30000 --eval-every 5000 --eval-episodes 1 \\
        --select-seeds 100 101 --report-seeds 0 1 2 3 4 5 6 7 8 9 --methods copdac_q sac offpac
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_pfpn.envs  # noqa: F401  (registers the puddle world)
from sb3_pfpn.experiments.dpg_paper.learners import LEARNERS, LinearLearner, TileIndices, run_learner

__all__ = [
    "ENVS",
    "GAMMA",
    "SIGMA_BETAS",
    "TILES",
    "auc",
    "best_config",
    "default_grid",
    "job_key",
    "main",
    "make_learner",
    "report",
    "run_job",
    "summary_rows",
    "trace_run",
    "zero_action_return",
]

ENVS = ("MountainCarContinuous-v0", "Pendulum-v1", "sb3_pfpn/PuddleWorld-v0")
GAMMA = {"sb3_pfpn/PuddleWorld-v0": 0.999}
#: Tile coding of every task (the paper does not give its tilings).
TILES = {"n_tilings": 8, "n_tiles": 6}


#: COPDAC-Q's critic step sizes (alpha_w = alpha_v); 0.01 since every puddle-world config above it diverged
#: with the paper's unbounded actor.
COPDAC_CRITIC_STEPS = [1e-2, 1e-1, 1.0]
#: SAC's and OffPAC's (alpha_theta, alpha_v) grid; alpha_sigma = alpha_theta.
STOCHASTIC_GRID = ([1e-3, 1e-2], [1e-1, 1.0])
#: Behaviour std of COPDAC-Q and OffPAC as a fraction of the half-range: half the legal range's
#: half (0.5) and the stochastic policies' initial std, half the legal range (1.0). The paper sweeps
#: its variance parameters in 5.1 and gives no behaviour variance in 5.2; 1.0 was added after the
#: 100k puddle-world run, whose failed seeds never found the goal (docs/algorithms/dpg.md).
SIGMA_BETAS = [0.5, 1.0]


def default_grid() -> dict[str, list[dict[str, float]]]:
    """Each method's grid: step sizes, and the behaviour std where a method has one (the paper gives no grids).

    :return: ``{method: [config, ...]}``; COPDAC-Q: 2 actor x 3 critic step sizes x 2 ``sigma_beta``
        (12); SAC: 2 x 2 step sizes (4); OffPAC: 2 x 2 step sizes x 2 ``sigma_beta`` (8)
    """
    copdac = [
        {"alpha_theta": at, "alpha_w": aw, "alpha_v": aw, "sigma_beta": sb}
        for sb, at, aw in itertools.product(SIGMA_BETAS, [1e-3, 1e-2], COPDAC_CRITIC_STEPS)
    ]
    return {
        "copdac_q": copdac,
        "copdac_q_bounded": [dict(c) for c in copdac],
        "sac": [{"alpha_theta": at, "alpha_v": av} for at, av in itertools.product(*STOCHASTIC_GRID)],
        "offpac": [
            {"alpha_theta": at, "alpha_v": av, "sigma_beta": sb}
            for sb, (at, av) in itertools.product(SIGMA_BETAS, itertools.product(*STOCHASTIC_GRID))
        ],
    }


def auc(curve: list[list[float]]) -> float:
    """Mean test return over the curve's points (the selection criterion)."""
    return float(np.mean([r for _, r in curve]))


def make_learner(method: str, env: gym.Env, config: dict[str, Any], seed: int) -> LinearLearner:
    """A fresh learner of ``method`` on the task's tile coding, discount and action box.

    :param method: a key of ``sb3_pfpn.experiments.dpg_paper.learners.LEARNERS``
    :param env: the task (its spec id gives the discount)
    :param config: the learner's step sizes (and ``sigma_beta``, ``actor_bias``, ...)
    :param seed: seed of the learner's noise
    """
    assert isinstance(env.observation_space, gym.spaces.Box) and isinstance(env.action_space, gym.spaces.Box)
    assert env.spec is not None
    features = TileIndices(env.observation_space, **TILES)
    gamma = GAMMA.get(env.spec.id, 0.99)
    return LEARNERS[method](features, env.action_space.low, env.action_space.high, gamma, seed, **config)


def run_job(
    method: str,
    env_id: str,
    config: dict[str, float],
    seed: int,
    steps: int,
    eval_every: int,
    eval_episodes: int,
    max_episode_steps: int = 5000,
) -> dict[str, Any]:
    """One training run; the record (curve, AUC, final test return, divergence, wall time).

    :param method: ``"copdac_q"``, ``"sac"`` or ``"offpac"``
    :param env_id: gymnasium id
    :param config: the learner's step sizes (and ``sigma_beta``)
    :param seed: run seed (noise and env)
    :param steps: training steps
    :param eval_every: steps between tests of the mean policy
    :param eval_episodes: episodes per test
    :param max_episode_steps: episode cut (the paper: 5000)
    """
    learner = make_learner(method, gym.make(env_id), config, seed)
    result = run_learner(learner, env_id, steps, seed, eval_every, eval_episodes, max_episode_steps)
    curve = result["curve"]
    diverged = result["diverged"]
    return {
        "method": method,
        "env": env_id,
        "config": config,
        "seed": seed,
        "steps": steps,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "curve": curve,
        "diverged": diverged,
        "auc": None if diverged else auc(curve),
        "final_return": None if diverged else curve[-1][1],
        "episodes": result["episodes"],
        "final_terminated": result["final_terminated"],
        "wall_s": result["wall_s"],
        "tiles": TILES,
        "max_episode_steps": max_episode_steps,
    }


def trace_run(
    method: str,
    env_id: str,
    config: dict[str, Any],
    seed: int,
    steps: int,
    window: int = 2000,
    max_episode_steps: int = 5000,
) -> dict[str, Any]:
    """Where one training run's agent goes: a diagnostic of the same training loop as :func:`run_job`, no tests.

    :param method: a key of ``sb3_pfpn.experiments.dpg_paper.learners.LEARNERS``
    :param env_id: gymnasium id
    :param config: the learner's step sizes (and ``sigma_beta``, ``actor_bias``, ...)
    :param seed: run seed (noise and env), as in :func:`run_job`
    :param steps: training steps
    :param window: the last ``window`` training steps are summarised
    :param max_episode_steps: episode cut (the paper: 5000)
    :return: ``first_terminal`` (training step of the first terminal state, None if never),
        ``terminals`` (episodes that ended in a terminal state), ``obs_mean`` / ``obs_std`` of the
        observations over the window ``(d,)``, ``mu_mean`` (mean action over the window's
        states, ``(m,)``), ``mu_at_bound`` (fraction of those within 0.1% of a bound, ``(m,)``)
    """
    env = gym.make(env_id, max_episode_steps=max_episode_steps)
    learner = make_learner(method, env, config, seed)
    obs, _ = env.reset(seed=seed)
    first_terminal, terminals, last = None, 0, []
    for t in range(1, steps + 1):
        action = learner.behaviour(obs)
        next_obs, reward, terminated, truncated, _ = env.step(np.clip(action, learner.low, learner.high))
        learner.update(obs, action, float(reward), next_obs, terminated)
        obs = next_obs
        if t > steps - window:
            last.append(np.asarray(obs, dtype=float))
        if terminated:
            terminals += 1
            first_terminal = t if first_terminal is None else first_terminal
        if terminated or truncated:
            obs, _ = env.reset()
    states = np.array(last)
    mu = np.array([learner.mean_action(s) for s in states])
    span = learner.high - learner.low
    at_bound = (np.minimum(mu - learner.low, learner.high - mu) <= 1e-3 * span).mean(axis=0)
    return {
        "method": method,
        "env": env_id,
        "config": config,
        "seed": seed,
        "steps": steps,
        "window": window,
        "first_terminal": first_terminal,
        "terminals": terminals,
        "obs_mean": states.mean(axis=0).tolist(),
        "obs_std": states.std(axis=0).tolist(),
        "mu_mean": mu.mean(axis=0).tolist(),
        "mu_at_bound": at_bound.tolist(),
    }


def zero_action_return(env_id: str, seeds: list[int], max_episode_steps: int = 5000) -> float:
    """Mean return of the zero action on the test episodes of ``seeds`` (seeds ``10_000 + seed``, as the tests).

    The reference a learner must beat (on pendulum, zero torque; on mountain car, no action cost).
    """
    env = gym.make(env_id, max_episode_steps=max_episode_steps)
    assert isinstance(env.action_space, gym.spaces.Box)
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    total = 0.0
    for seed in seeds:
        env.reset(seed=10_000 + seed)
        done = False
        while not done:
            _, reward, terminated, truncated, _ = env.step(zero)
            total += float(reward)
            done = terminated or truncated
    return total / len(seeds)


def _config_key(config: dict[str, float]) -> tuple:
    return tuple(sorted(config.items()))


def best_config(runs: list[dict[str, Any]], env_id: str, method: str, seeds: list[int]) -> dict[str, float] | None:
    """The config of (env, method) with the best mean AUC over ``seeds`` (a diverged seed ranks it last).

    Only configs run on every seed of ``seeds`` compete; None when there is none.
    """
    by: dict[tuple, list[dict[str, Any]]] = {}
    for r in runs:
        if r["env"] == env_id and r["method"] == method and r["seed"] in seeds:
            by.setdefault(_config_key(r["config"]), []).append(r)
    scored = []
    for rs in by.values():
        if {r["seed"] for r in rs} >= set(seeds):
            diverged = any(r["diverged"] for r in rs)
            score = -float("inf") if diverged else statistics.mean(r["auc"] for r in rs)
            scored.append((not diverged, score, rs[0]["config"]))
    if not scored:
        return None
    return max(scored, key=lambda x: (x[0], x[1]))[2]


def summary_rows(
    runs: list[dict[str, Any]], envs: list[str], methods: list[str], select: list[int], report: list[int]
) -> list[dict[str, Any]]:
    """Per (env, method): the config selected on ``select`` and its runs on ``report``."""
    rows = []
    for env_id in envs:
        for method in methods:
            config = best_config(runs, env_id, method, select)
            if config is None:
                continue
            rs = sorted(
                (
                    r
                    for r in runs
                    if r["env"] == env_id
                    and r["method"] == method
                    and r["seed"] in report
                    and _config_key(r["config"]) == _config_key(config)
                ),
                key=lambda r: r["seed"],
            )
            rows.append({"env": env_id, "method": method, "config": config, "runs": rs})
    return rows


def job_key(method: str, env_id: str, config: dict[str, float], seed: int, args: argparse.Namespace) -> str:
    """What makes two runs the same job."""
    return json.dumps(
        [method, env_id, sorted(config.items()), seed, args.steps, args.eval_every, args.eval_episodes, args.max_episode_steps]
    )


def report(args: argparse.Namespace, runs: list[dict[str, Any]]) -> list[str]:
    """The markdown table and the figures."""
    import matplotlib

    from sb3_pfpn.benchmark.run import machine_info

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    info = machine_info()
    rows = summary_rows(runs, args.envs, args.methods, args.select_seeds, args.report_seeds)
    lines = [
        "# DPG paper 5.2 by its protocol: COPDAC-Q vs SAC vs OffPAC (incremental, linear, tile coding)"
        if args.max_episode_steps == 5000
        else f"# DPG's linear learners on the 5.2 machinery with {args.max_episode_steps}-step episodes "
        "(not the paper's protocol: it cuts episodes at 5000 steps)",
        "",
        "`copdac_q` is the paper's unbounded linear actor; `copdac_q_bounded` (a deviation) squashes it into the "
        'action box, the twin of `DPG("LinearPolicy", policy_kwargs=dict(bounded_actor=True))`.',
        "",
        f"- command: `{info['command']}`; date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} cores",
        f"- {args.steps} training steps per run; episodes cut at {args.max_episode_steps} steps (training and tests); "
        "gamma 0.99 "
        f"({GAMMA}); tile coding {TILES} per task (features sum to 1); test = capped mean action, "
        f"{args.eval_episodes} episode(s) every {args.eval_every} steps; AUC = mean test return over the curve",
        f"- step sizes selected on seeds {args.select_seeds} (best mean AUC; a diverged seed ranks a config last), "
        f"reported on seeds {args.report_seeds}",
        "",
        "| task | method | selected config | report seeds | final test return, mean (95% CI) | mean AUC | final test "
        "reached a terminal state (goal) |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_id in args.envs:
        zero = zero_action_return(env_id, args.report_seeds, args.max_episode_steps)
        lines.append(f"| {env_id} | zero action (reference) | - | {len(args.report_seeds)} | {zero:.1f} | - | - |")
    for row in rows:
        rs = row["runs"]
        label = " ".join(f"{k}={v}" if isinstance(v, bool) else f"{k}={v:g}" for k, v in row["config"].items())
        finals = [r["final_return"] for r in rs if not r["diverged"]]
        n_div = sum(r["diverged"] for r in rs)
        if len(finals) >= 2:
            half = 1.96 * statistics.stdev(finals) / np.sqrt(len(finals))
            final = f"{statistics.mean(finals):.1f} (+-{half:.1f})"
        else:
            final = "-"
        aucs = [r["auc"] for r in rs if not r["diverged"]]
        mean_auc = f"{statistics.mean(aucs):.1f}" if aucs else "-"
        goal = sum(r.get("final_terminated", 0.0) > 0 for r in rs)
        lines.append(
            f"| {row['env']} | {row['method']} | {label} | {len(rs)}{f' ({n_div} diverged)' if n_div else ''} "
            f"| {final} | {mean_auc} | {goal} of {len(rs)} |"
        )
    lines += ["", "Every config on the selection seeds (mean AUC, best first):", "", "| task | method | config | mean AUC |"]
    lines.append("|---|---|---|---|")
    for env_id in args.envs:
        for method in args.methods:
            by: dict[str, list[dict[str, Any]]] = {}
            for r in runs:
                if r["env"] == env_id and r["method"] == method and r["seed"] in args.select_seeds:
                    by.setdefault(json.dumps(sorted(r["config"].items())), []).append(r)
            scored = [
                (statistics.mean(r["auc"] for r in rs) if all(not r["diverged"] for r in rs) else -np.inf, rs[0]["config"])
                for rs in by.values()
            ]
            for score, config in sorted(scored, key=lambda x: -x[0]):
                label = " ".join(f"{k}={v}" if isinstance(v, bool) else f"{k}={v:g}" for k, v in config.items())
                lines.append(f"| {env_id} | {method} | {label} | {score:.1f} |")
    for env_id in args.envs:
        fig, ax = plt.subplots(figsize=(5.5, 4), dpi=110)
        for row in (r for r in rows if r["env"] == env_id):
            rs = [r for r in row["runs"] if not r["diverged"]]
            if not rs:
                continue
            x = np.array([p[0] for p in rs[0]["curve"]])
            ys = np.array([[p[1] for p in r["curve"]] for r in rs])
            mean = ys.mean(0)
            half = 1.96 * ys.std(0, ddof=1) / np.sqrt(len(rs)) if len(rs) > 1 else np.zeros_like(mean)
            (line,) = ax.plot(x, mean, label=f"{row['method']} ({len(rs)} runs)")
            ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2)
        ax.set_title(f"{env_id}: test return of the mean policy (95% CI)", fontsize=8)
        ax.set_xlabel("training steps")
        ax.set_ylabel("return per episode (<= 5000 steps)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(Path(args.out_dir) / f"{args.name}_{env_id.replace('/', '_')}.png")
        plt.close(fig)
    return lines


def main(argv: list[str] | None = None) -> None:
    """Run the missing jobs of both phases, then rebuild the table and figures."""
    from sb3_pfpn.benchmark.run import append_record, load_records, machine_info

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--methods", nargs="+", default=["copdac_q", "copdac_q_bounded", "sac", "offpac"])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=1)
    parser.add_argument("--max-episode-steps", type=int, default=5000, help="episode cut (the paper: 5000)")
    parser.add_argument("--select-seeds", nargs="+", type=int, default=[100, 101])
    parser.add_argument("--report-seeds", nargs="+", type=int, default=list(range(10)))
    parser.add_argument("--grid", default=None, help="JSON {method: [config, ...]} replacing the default grid")
    parser.add_argument("--out-dir", default="benchmarks/results/dpg_standard_tasks")
    parser.add_argument("--name", default="dpg_paper_tasks")
    parser.add_argument("--report-only", action="store_true", help="rebuild the table and figures from the records")
    args = parser.parse_args(argv)
    grid = json.loads(args.grid) if args.grid else default_grid()
    jsonl = Path(args.out_dir) / f"{args.name}.jsonl"
    runs = [
        r
        for r in (load_records(jsonl) if jsonl.exists() else [])
        if r["steps"] == args.steps and r.get("max_episode_steps", 5000) == args.max_episode_steps
    ]
    done = {job_key(r["method"], r["env"], r["config"], r["seed"], args) for r in runs if r["eval_every"] == args.eval_every}

    def run(method: str, env_id: str, config: dict[str, float], seed: int) -> None:
        if job_key(method, env_id, config, seed, args) in done:
            return
        record = run_job(method, env_id, config, seed, args.steps, args.eval_every, args.eval_episodes, args.max_episode_steps)
        record["machine"] = machine_info()
        append_record(jsonl, record)
        runs.append(record)
        print(f"{method} {env_id} {config} seed {seed}: auc {record['auc']} ({record['wall_s']:.0f}s)", flush=True)

    for env_id in args.envs if not args.report_only else []:
        for method in args.methods:
            for config in grid[method]:
                for seed in args.select_seeds:
                    run(method, env_id, config, seed)
    for env_id in args.envs if not args.report_only else []:
        for method in args.methods:
            best = best_config(runs, env_id, method, args.select_seeds)
            if best:  # None: no config ran on every selection seed
                for seed in args.report_seeds:
                    run(method, env_id, best, seed)
    lines = report(args, runs)
    (Path(args.out_dir) / f"{args.name}.md").write_text("\n".join([*lines, ""]), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
