"""How the PFPN weight statistics behind the resampling criteria evolve in one PPO run.

Trains the benchmark's PPO PFPN job with resampling off and, every 20k steps, prints the
quantiles over all ``m * n`` particles of each particle's *mean* weight over the last 20k acted
states (the ``"mean"`` criterion's statistic), the share under 0.01 and under the default
threshold 0.05/n, and the smallest *running max* weight (the reference's ``"max"`` statistic,
over the whole run: its window never resets here). ``scripts/weight_windows.py`` runs it too.

Example (the measurement behind ``resample_criterion="mean"``, docs/results.md)::

    python -m sb3_pfpn.experiments.pfpn_claims weight_windows HalfCheetahBulletEnv-v0 200000
"""

from __future__ import annotations

import argparse

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_pfpn.benchmark.grid import Job
from sb3_pfpn.benchmark.run import build_model

__all__ = ["WeightWindows", "main"]


class WeightWindows(BaseCallback):
    """Print the window statistics of the head's weights every ``every`` env steps."""

    def __init__(self, head: object, every: int = 20_000) -> None:
        super().__init__()
        self.head, self.every, self.next = head, every, every
        self.last_sum: th.Tensor | None = None
        self.last_n = 0

    def _on_rollout_end(self) -> None:
        if self.num_timesteps < self.next:
            return
        self.next += self.every
        head = self.head
        folded = head.statistics()  # type: ignore[attr-defined]
        total, n = folded.weight_sum, folded.acted_states
        if self.last_sum is not None:
            mean = ((total - self.last_sum) / (n - self.last_n)).flatten().numpy()
            q = np.quantile(mean, [0, 0.05, 0.1, 0.25, 0.5])
            threshold = 0.05 / head.n_particles  # type: ignore[attr-defined]
            print(
                f"{self.num_timesteps} window mean-weight quantiles min/5/10/25/50%: {np.round(q, 4)} "
                f"frac<0.01: {(mean < 0.01).mean():.3f} frac<{threshold:g}: {(mean < threshold).mean():.3f} "
                f"running-max min: {float(folded.weight_max.min()):.3f}",
                flush=True,
            )
        self.last_sum, self.last_n = total, n

    def _on_step(self) -> bool:
        return True


def main(argv: list[str] | None = None) -> None:
    """Parse the env and budget, train, print."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("env_id")
    parser.add_argument("timesteps", type=int)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    job = Job("ppo", "pfpn", args.env_id, args.seed, args.timesteps, policy_kwargs={"resample": False})
    model, _ = build_model(job)
    model.learn(args.timesteps, callback=WeightWindows(model.policy.action_net))


if __name__ == "__main__":
    main()
