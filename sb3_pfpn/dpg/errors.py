"""The error DPG raises when its updates diverge."""

from __future__ import annotations

__all__ = ["DivergenceError", "divergence_error"]


class DivergenceError(RuntimeError, ValueError):
    """The updates produced non-finite parameters; the message names the step sizes to reduce.

    Also a ``ValueError``, so an rl_zoo3 ``-optimize`` search prunes a diverging trial instead of stopping.
    """


def divergence_error(n_updates: int, alphas: dict[str, float]) -> DivergenceError:
    """The error for non-finite parameters after ``n_updates`` updates at step sizes ``alphas``."""
    return DivergenceError(
        f"DPG diverged after {n_updates} updates (non-finite actor, critic or w) with step sizes {alphas}. "
        "Reduce alpha_theta / alpha_w / alpha_v (the critic must learn faster than the actor, but stably), "
        "or normalise rewards (VecNormalize)."
    )
