"""The DPG paper's continuous-bandit experiment (Silver et al. 2014, section 5.1), by the paper's protocol.

- **COPDAC-B** is the package's own ``sb3_pfpn.DPG``: ``LinearPolicy`` on the constant
  state without bias (``mu = theta``), behaviour ``N(theta, sigma_beta^2 I)``, least-squares critic
  (``critic="lstsq"``) of the reward on ``[a - theta, 1, 1]`` refitted on each batch of ``2m`` steps,
  one actor step per batch. The ``2m`` steps of a batch run as ``2m`` parallel one-step bandits
  (a vectorised env: the same transitions, ``2m`` times fewer Python loops). With ``mu = theta``,
  ``J = I`` and the actor step ``theta += alpha J J^T w`` equals the natural one.
- **SAC-B** (numpy, a baseline of this experiment only): the isotropic Gaussian
  ``N(theta, exp(y) I)`` (one scalar log-variance ``y``) adapting ``theta`` and ``y``; its critic
  is the least-squares fit of the cost on ``[psi, 1]`` with the compatible features
  ``psi = grad_{theta, y} log pi(a)``, refitted on each batch of ``2m`` steps; one vanilla
  policy-gradient step per batch, ``(theta, y) -= (alpha_theta, alpha_y) * g``. Two readings of
  the paper's eq. 3: ``g = mean(psi (psi^T w + b))`` (the full fitted Q, bias inside, "bias in")
  and ``g = mean(psi psi^T) w`` (the bias kept out). ``fixed_y=True`` is the paper's second
  experiment: the variance fixed (at COPDAC-B's ``sigma_beta^2``), the mean only adapted.

Metric: the cost of the mean action ``theta`` after every batch (exploration is not penalised).

Command line (``main``; ``scripts/bandit_reproduction.py`` runs it too): every (m, method, config,
seed) is one job; finished jobs are appended to ``<out>/bandit.jsonl`` (cost curve subsampled to ~60
log-spaced points, and the selection metric) and a rerun skips them. Selection: per (m, method), the
config with the lowest mean over the seeds of ``log10(mean cost of theta over the last 10% of
batches)`` (a diverged run counts as +inf). Writes ``bandit.md`` (best configs, final costs, the
COPDAC-B/SAC-B ratios) and ``bandit_m<m>.png`` (one figure per m, like the paper's Figure 1: cost of
the mean vs steps, log scale, median and min-max band over the seeds).

Example (the committed run)::

    python -m sb3_pfpn.experiments.dpg_paper bandit --dims 10 25 50 --seeds 0 1 2 3 4 --steps 20000
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise

from sb3_pfpn.dpg.dpg import DPG
from sb3_pfpn.envs.bandit import ContinuousBanditEnv

__all__ = [
    "LOG_Y_RANGE",
    "METHODS",
    "best_configs",
    "copdac_b_theta",
    "final_log_cost",
    "key",
    "main",
    "make_copdac_b",
    "run_config",
    "run_copdac_b",
    "run_sac_b",
    "sac_b_gradient",
    "subsample",
    "sweep_configs",
]

#: SAC-B's log-variance ``y`` is clipped to this range (variance 1e-12 to 1e4) so that a run whose
#: variance collapses stays finite; the paper gives no such detail.
LOG_Y_RANGE = (math.log(1e-12), math.log(1e4))


def make_copdac_b(m: int, seed: int, alpha: float, sigma: float = 1.0) -> tuple[DPG, ContinuousBanditEnv]:
    """COPDAC-B as a ``DPG`` model on ``2m`` parallel copies of the m-dimensional bandit (``theta_0 = 0``).

    :param m: action dimension
    :param seed: seed of the problem (``C``) and of the run
    :param alpha: actor step size (``theta += alpha w``)
    :param sigma: behaviour std ``sigma_beta`` in action units
    :return: the model and one (unwrapped) bandit of the problem, whose ``cost`` scores ``theta``
    """
    batch = 2 * m
    env = make_vec_env("sb3_pfpn/ContinuousBandit-v0", n_envs=batch, seed=seed, env_kwargs=dict(m=m, problem_seed=seed))
    assert isinstance(env.action_space, spaces.Box)
    bound = float(env.action_space.high[0])
    noise = NormalActionNoise(np.zeros(m), np.full(m, sigma / bound))  # noise lives in the scaled space
    model = DPG(
        "LinearPolicy",
        env,
        # the paper's COPDAC-B: mu = theta on the raw (constant) state, unbounded, no bias
        policy_kwargs=dict(actor_bias=False, bounded_actor=False, features_extractor_class="FlattenExtractor"),
        critic="lstsq",
        incremental=False,
        natural=True,
        alpha_theta=alpha,
        batch_size=batch,
        train_freq=1,  # one vectorised step = one batch of 2m transitions
        learning_starts=0,
        action_noise=noise,
        buffer_size=4 * batch,
        seed=seed,
        device="cpu",
    )
    with th.no_grad():
        _theta_layer(model).weight.zero_()  # theta = 0
    return model, ContinuousBanditEnv(m=m, problem_seed=seed)


def _theta_layer(model: BaseAlgorithm) -> th.nn.Linear:
    """COPDAC-B's actor layer (weight ``(m, 1)`` on the constant state: ``theta``)."""
    assert isinstance(model, DPG)
    layer = model.policy.actor.head[0]
    assert isinstance(layer, th.nn.Linear)
    return layer


def copdac_b_theta(model: BaseAlgorithm) -> np.ndarray:
    """COPDAC-B's ``theta`` ``(m,)`` (the mean action)."""
    return _theta_layer(model).weight.detach().numpy()[:, 0].astype(np.float64)


def run_copdac_b(m: int, seed: int, alpha: float, steps: int, sigma: float = 1.0) -> list[tuple[int, float]]:
    """COPDAC-B on the m-dimensional bandit with problem seed ``seed``.

    :param m: action dimension
    :param seed: seed of the problem (``C``) and of the run
    :param alpha: actor step size
    :param steps: environment steps (a multiple of ``2m``)
    :param sigma: behaviour std ``sigma_beta`` in action units
    :return: ``(step, cost of theta)`` at the start and after every batch (inf from a divergence on)
    """
    model, env = make_copdac_b(m, seed, alpha, sigma)
    curve = _CostCurve(env, 2 * m)
    model.learn(steps, callback=curve)
    curve.record(steps)
    return curve.curve


class _CostCurve(BaseCallback):
    """Cost of COPDAC-B's ``theta`` after every batch (inf from a divergence on).

    SB3 calls ``_on_step`` after each vectorised step and before that step's update, so the
    ``theta`` seen at step ``t`` is the one after the batch ending at ``t - 2m``.
    """

    def __init__(self, env: ContinuousBanditEnv, batch: int) -> None:
        super().__init__()
        self.env, self.batch = env, batch
        self.curve: list[tuple[int, float]] = []

    def record(self, step: int) -> None:
        """Append ``(step, cost of theta)``."""
        theta = copdac_b_theta(self.model)
        ok = np.all(np.isfinite(theta)) and np.all(np.abs(theta) < 1e6) and not (self.curve and math.isinf(self.curve[-1][1]))
        self.curve.append((step, self.env.cost(theta) if ok else math.inf))

    def _on_step(self) -> bool:
        self.record(int(self.num_timesteps) - self.batch)
        return True


def sac_b_gradient(
    actions: np.ndarray, costs: np.ndarray, theta: np.ndarray, y: float, bias_in_gradient: bool
) -> tuple[np.ndarray, float, np.ndarray]:
    """SAC-B's critic fit and policy-gradient estimate of the expected cost from one batch.

    :param actions: behaviour actions ``(B, m)`` drawn from ``N(theta, exp(y) I)``
    :param costs: their costs ``(B,)``
    :param theta: policy mean ``(m,)``
    :param y: log-variance
    :param bias_in_gradient: ``g = mean(psi (psi^T w + b))`` (True) or ``mean(psi psi^T) w`` (False)
    :return: ``g_theta`` ``(m,)``, ``g_y`` and the critic's ``[w, b]`` ``(m + 2,)``
    """
    m = actions.shape[1]
    var = math.exp(y)
    diff = actions - theta
    psi = np.concatenate([diff / var, (-0.5 * m + 0.5 * (diff**2).sum(1, keepdims=True) / var)], axis=1)  # (B, m+1)
    design = np.concatenate([psi, np.ones((psi.shape[0], 1))], axis=1)
    sol = np.linalg.lstsq(design, costs, rcond=None)[0]
    q = design @ sol if bias_in_gradient else psi @ sol[:-1]
    g = psi.T @ q / psi.shape[0]
    return g[:m], float(g[m]), sol


def run_sac_b(
    m: int,
    seed: int,
    alpha: float,
    steps: int,
    y0: float = 0.0,
    alpha_y: float = 0.0,
    bias_in_gradient: bool = False,
    fixed_y: bool = False,
) -> list[tuple[int, float]]:
    """SAC-B on the same bandit.

    :param m: action dimension
    :param seed: seed of the problem (``C``) and of the run
    :param alpha: step size of the mean ``theta``
    :param steps: environment steps (a multiple of ``2m``)
    :param y0: initial log-variance ``y`` (``exp(y0)`` is the initial variance)
    :param alpha_y: step size of ``y`` (ignored with ``fixed_y``)
    :param bias_in_gradient: whether the critic's bias enters the gradient estimate
    :param fixed_y: keep ``y = y0`` (the paper's second experiment: COPDAC-B's fixed variance)
    :return: ``(step, cost of theta)`` at the start and after every batch (inf from a divergence on)
    """
    env = ContinuousBanditEnv(m=m, problem_seed=seed)
    rng = np.random.default_rng(10_000 + seed)
    theta, y = np.zeros(m), float(y0)
    batch = 2 * m
    curve = [(0, env.cost(theta))]
    for t in range(batch, steps + 1, batch):
        actions = theta + math.exp(0.5 * y) * rng.normal(size=(batch, m))
        diff = actions - env.a_star
        costs = np.einsum("bi,ij,bj->b", diff, env.C, diff)
        g_theta, g_y, _ = sac_b_gradient(actions, costs, theta, y, bias_in_gradient)
        theta = theta - alpha * g_theta
        if not fixed_y:
            y = float(np.clip(y - alpha_y * g_y, *LOG_Y_RANGE))
        if not (np.all(np.isfinite(theta)) and np.all(np.abs(theta) < 1e6)):
            curve += [(s, math.inf) for s in range(t, steps + 1, batch)]
            break
        curve.append((t, env.cost(theta)))
    return curve


# ----- the sweep ------------------------------------------------------------------------
#: Methods of the sweep: COPDAC-B, SAC-B's two readings, and the second experiment's SAC-B (fixed variance).
METHODS = ("COPDAC-B", "SAC-B (bias out)", "SAC-B (bias in)", "SAC-B fixed var (bias out)", "SAC-B fixed var (bias in)")


def sweep_configs(method: str, alphas: list[float], variances: list[float], alpha_ys: list[float]) -> list[dict[str, float]]:
    """Every config of ``method`` on the grid (``variance``: sigma_beta^2 for COPDAC-B, SAC-B's initial or fixed exp(y)).

    :param method: one of :data:`METHODS`
    :param alphas: step sizes of the mean
    :param variances: COPDAC-B's sigma_beta^2, SAC-B's initial variance exp(y_0), or its fixed variance
    :param alpha_ys: SAC-B's step sizes of ``y`` (adaptive-variance methods only)
    :return: a list of ``{"alpha", "variance"[, "alpha_y"]}``
    """
    if method.startswith("SAC-B (bias"):
        return [{"alpha": a, "variance": v, "alpha_y": ay} for a in alphas for v in variances for ay in alpha_ys]
    return [{"alpha": a, "variance": v} for a in alphas for v in variances]


def run_config(method: str, m: int, seed: int, steps: int, config: dict[str, float]) -> list[tuple[int, float]]:
    """One run of ``method`` with ``config`` (see :func:`sweep_configs`); the cost curve."""
    if method == "COPDAC-B":
        return run_copdac_b(m, seed, config["alpha"], steps, sigma=math.sqrt(config["variance"]))
    return run_sac_b(
        m,
        seed,
        config["alpha"],
        steps,
        y0=math.log(config["variance"]),
        alpha_y=config.get("alpha_y", 0.0),
        bias_in_gradient=method.endswith("(bias in)"),
        fixed_y=method.startswith("SAC-B fixed"),
    )


def final_log_cost(curve: list[tuple[int, float]], fraction: float = 0.1) -> float:
    """``log10`` of the mean cost over the last ``fraction`` of the curve's points (inf when diverged)."""
    tail = [c for _, c in curve[-max(1, int(len(curve) * fraction)) :]]
    mean = float(np.mean(tail))
    return math.log10(mean) if math.isfinite(mean) and mean > 0 else math.inf


def subsample(curve: list[tuple[int, float]], points: int = 60) -> list[tuple[int, float]]:
    """About ``points`` points of the curve, log-spaced in the step (first and last kept), for storage."""
    idx = np.unique(np.round(np.geomspace(1, len(curve), points)).astype(int) - 1)
    return [curve[0], *(curve[i] for i in idx if i > 0)]


def key(method: str, m: int, seed: int, steps: int, config: dict[str, float]) -> str:
    """What makes two jobs the same."""
    return json.dumps([method, m, seed, steps, sorted(config.items())])


def best_configs(runs: list[dict[str, Any]], m: int, method: str, seeds: list[int]) -> tuple[dict[str, float], list]:
    """The best config of (m, method) over ``seeds`` and its runs."""
    by: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        if r["m"] == m and r["method"] == method and r["seed"] in seeds:
            by.setdefault(json.dumps(sorted(r["config"].items())), []).append(r)
    complete = [rs for rs in by.values() if {r["seed"] for r in rs} >= set(seeds)]

    def score(rs: list[dict[str, Any]]) -> tuple[int, float]:
        finite = [r["metric"] for r in rs if math.isfinite(r["metric"])]
        return len(rs) - len(finite), statistics.mean(finite) if finite else math.inf

    best = min(complete, key=score)
    return best[0]["config"], sorted(best, key=lambda r: r["seed"])


def main(argv: list[str] | None = None) -> None:
    """Run the missing jobs, then write the table and one plot per m."""
    import matplotlib

    from sb3_pfpn.benchmark.run import append_record, load_records, machine_info

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dims", nargs="+", type=int, default=[10, 25, 50])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--alphas", nargs="+", type=float, default=[0.1, 0.3, 0.9])
    parser.add_argument("--sac-extra-alphas", nargs="+", type=float, default=[1e-3, 1e-2])
    parser.add_argument("--variances", nargs="+", type=float, default=[1e-4, 1e-2, 1.0])
    parser.add_argument("--alpha-ys", nargs="+", type=float, default=[1e-2, 1e-1])
    parser.add_argument("--out-dir", default="benchmarks/results/dpg_bandit")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    out = Path(args.out_dir)
    jsonl = out / "bandit.jsonl"
    runs = load_records(jsonl) if jsonl.exists() else []
    done = {key(r["method"], r["m"], r["seed"], r["steps"], r["config"]) for r in runs}
    grids = {}
    for meth in args.methods:
        alphas = args.alphas + ([] if meth == "COPDAC-B" else args.sac_extra_alphas)
        grids[meth] = sweep_configs(meth, alphas, args.variances, args.alpha_ys)
    for m in args.dims:
        for meth in args.methods:
            for config in grids[meth]:
                for seed in args.seeds:
                    if key(meth, m, seed, args.steps, config) in done:
                        continue
                    curve = run_config(meth, m, seed, args.steps, config)
                    record = {
                        "method": meth, "m": m, "seed": seed, "steps": args.steps, "config": config,
                        "metric": final_log_cost(curve), "final_cost": curve[-1][1], "curve": subsample(curve),
                    }  # fmt: skip
                    append_record(jsonl, record)
                    runs.append(record)
            print(f"m={m} {meth}: done", flush=True)
    runs = [r for r in runs if r["steps"] == args.steps]
    info = machine_info()
    lines = [
        "# The DPG paper's bandit (section 5.1) by its protocol: COPDAC-B vs SAC-B",
        "",
        f"- command: `{info['command']}`; date: {info['date']}; machine: {info['cpu_model']}, {info['cpu_count']} "
        f"cores; sb3_pfpn {info['sb3_pfpn']}, torch {info['torch']}",
        f"- {args.steps} steps per run (batches of 2m steps, one actor step per batch), seeds {args.seeds} "
        "(problem seed = run seed), theta_0 = 0, a* = 4, C = random rotation of diag of random {0.1, 1}",
        f"- grids: mean step size {args.alphas} (SAC-B also {args.sac_extra_alphas}); variance (COPDAC-B "
        f"sigma_beta^2, SAC-B initial exp(y), fixed-variance SAC-B's exp(y)) {args.variances}; SAC-B alpha_y "
        f"{args.alpha_ys}",
        "- selection: per (m, method), fewest diverged seeds, then lowest mean over the other seeds of log10(mean "
        "cost of theta over the last 10% of batches); the same seeds report (the paper: 'best parameters', 5 runs); "
        "inf = diverged",
        "",
        "| m | method | best config | diverged seeds | final cost of theta, median (min-max) | median ratio to COPDAC-B |",
        "|---|---|---|---|---|---|",
    ]
    best = {(m, meth): best_configs(runs, m, meth, args.seeds) for m in args.dims for meth in args.methods}
    for m in args.dims:
        ref = statistics.median(r["final_cost"] for r in best[m, "COPDAC-B"][1]) if "COPDAC-B" in args.methods else math.nan
        for meth in args.methods:
            config, rs = best[m, meth]
            finals = [r["final_cost"] for r in rs]
            med = statistics.median(finals)
            label = " ".join(f"{k}={v:g}" for k, v in config.items())
            n_div = sum(not math.isfinite(f) for f in finals)
            spread = f"{min(finals):.3g} to {max(finals):.3g}"
            lines.append(f"| {m} | {meth} | {label} | {n_div} | {med:.3g} ({spread}) | {med / ref:.3g} |")
    lines += ["", "Curves: `bandit_m<m>.png`; every run: `bandit.jsonl`.", ""]
    (out / "bandit.md").write_text("\n".join(lines), encoding="utf-8")
    for m in args.dims:
        fig, ax = plt.subplots(figsize=(5.5, 4), dpi=110)
        for meth in args.methods:
            config, rs = best[m, meth]
            x = np.array([p[0] for p in rs[0]["curve"]])
            ys = np.array([[p[1] for p in r["curve"]] for r in rs])
            n_div = int(np.sum(~np.isfinite(ys[:, -1])))
            (line,) = ax.plot(x, np.median(ys, axis=0), label=meth + (f" ({n_div} of {len(rs)} diverged)" if n_div else ""))
            ax.fill_between(x, ys.min(axis=0), ys.max(axis=0), color=line.get_color(), alpha=0.15)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(top=10 * best[m, args.methods[0]][1][0]["curve"][0][1])
        ax.set_title(f"bandit, m = {m}: cost of the mean action (median, min-max of {len(args.seeds)} runs)", fontsize=8)
        ax.set_xlabel("time-steps")
        ax.set_ylabel("cost")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"bandit_m{m}.png")
        plt.close(fig)
    print((out / "bandit.md").read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
