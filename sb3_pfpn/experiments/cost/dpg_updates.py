"""Update throughput of DPG's incremental mode (what ``scripts/bench_dpg_updates.py`` runs).

Two numbers per configuration, both in one process with ``torch.set_num_threads(1)``:

- ``update_s_median``: median wall time of one ``DPG._update`` on one stored transition
  (the update alone: features, actor forward, compatible terms, critic and actor steps);
- ``learn_steps_per_s`` and ``collect_steps_per_s``: ``learn()`` throughput with one update per
  env step, and with no update at all (``learning_starts`` past the budget). Their difference
  gives ``learn_updates_per_s = 1 / (1/learn - 1/collect)``, the rate of everything ``learn()``
  adds per update (``train()``, ``set_training_mode``, the buffer reads).

The step sizes are tiny (``1e-6``) so the repeated update of one transition cannot diverge;
the work per update does not depend on their values.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import torch as th

from sb3_pfpn.common.features import TileCoding
from sb3_pfpn.dpg.dpg import DPG

__all__ = ["CONFIGS", "bench"]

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
