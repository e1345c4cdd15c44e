"""The section-5.1 bandit by the paper's protocol: COPDAC-B's batch, and the gap to SAC-B at m = 10 (seconds)."""

from __future__ import annotations

import math

import numpy as np

from sb3_pfpn.experiments.dpg_paper.bandit import make_copdac_b, run_copdac_b, run_sac_b


def test_copdac_b_batch_is_the_latest_2m_transitions() -> None:
    """With 2m parallel bandits the least-squares batch is the newest buffer row of every env, nothing older."""
    model, _ = make_copdac_b(m=3, seed=0, alpha=0.3, sigma=0.5)
    model.learn(6 * 5)  # five batches of 2m = 6
    rb = model.replay_buffer
    batch = model._recent_transitions(6)
    newest = (rb.pos - 1) % rb.buffer_size
    np.testing.assert_array_equal(batch.actions.numpy(), rb.actions[newest])
    np.testing.assert_array_equal(batch.rewards.numpy()[:, 0], rb.rewards[newest])


def test_copdac_b_beats_sac_b_by_two_orders_at_m10() -> None:
    """4000 steps at m = 10: COPDAC-B (sigma_beta^2 = 1e-4) against the best of a small SAC-B grid.

    With eq. 3 as printed (the critic's bias inside the gradient) SAC-B stays >= 100x above
    COPDAC-B; with the bias kept out it is within 10x of it (the paper's gap rests on that reading).
    """
    copdac = run_copdac_b(10, 0, alpha=0.9, steps=4000, sigma=0.01)[-1][1]
    sac_in = min(
        run_sac_b(10, 0, a, 4000, y0=math.log(v), alpha_y=0.01, bias_in_gradient=True)[-1][1]
        for a in (0.01, 0.1, 0.3)
        for v in (1e-2, 1.0)
    )
    sac_out = run_sac_b(10, 0, 0.3, 4000, y0=math.log(1e-4), alpha_y=0.1, bias_in_gradient=False)[-1][1]
    initial = run_copdac_b(10, 0, alpha=0.9, steps=20, sigma=0.01)[0][1]
    assert copdac < 1e-4 * initial
    assert sac_in > 100 * copdac
    assert sac_out < 10 * copdac
