"""Dead-particle resampling (spec §3): revival, mass sharing, untouched live particles,
optimizer moments, and never inside a gradient phase."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

import sb3_pfpn  # noqa: F401  (aliases)
from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import MIN_JITTER, ParticleHead, even_particles

M, N, LATENT = 3, 6, 8
DEAD = [(0, 1), (0, 4), (1, 0), (2, 5)]


def make_head(seed: int = 0) -> ParticleHead:
    th.manual_seed(seed)
    loc, std = even_particles(np.full(M, -1.0), np.full(M, 1.0), N)
    head = ParticleHead(LATENT, loc, std, resample_interval=1)
    with th.no_grad():
        head.logits_net.weight.normal_(0, 0.3)
        head.logits_net.bias.normal_(0, 0.3)
        head.log_std.add_(th.randn(M, N) * 0.1)
        for i, j in DEAD:  # make them truly dead: tiny weight in every state
            head.logits_net.weight[i * N + j].zero_()
            head.logits_net.bias[i * N + j] = -40.0
    return head


def act(head: ParticleHead, n_states: int = 256, seed: int = 1) -> th.Tensor:
    latent = th.randn(n_states, LATENT, generator=th.Generator().manual_seed(seed))
    with th.no_grad(), head.tracking():
        head.observe(ParticleMixture(head(latent), head.loc, head.std))
    return latent


def weights(head: ParticleHead, latent: th.Tensor) -> th.Tensor:
    with th.no_grad():
        return th.softmax(head(latent), dim=-1)


def targets_of(head: ParticleHead, before_weight: th.Tensor) -> dict[tuple[int, int], int]:
    """Which live particle each dead one copied (identified by its copied logits row)."""
    found = {}
    for i, j in DEAD:
        row = head.logits_net.weight[i * N + j]
        matches = [t for t in range(N) if (i, t) not in DEAD and th.equal(row, before_weight[i * N + t])]
        assert len(matches) == 1, f"dead particle {(i, j)} did not copy exactly one live row"
        found[(i, j)] = matches[0]
    return found


def test_statistics_find_exactly_the_dead_particles() -> None:
    head = make_head()
    assert not head.dead_mask().any()  # nothing is dead before any acted state
    act(head)
    assert head.statistics().acted_states == 256 == int(head.n_acted)
    assert sorted(map(tuple, th.nonzero(head.dead_mask()).tolist())) == sorted(DEAD)


def test_dead_particle_is_revived_next_to_a_live_target() -> None:
    head = make_head()
    act(head)
    loc0, log_std0 = head.loc.detach().clone(), head.log_std.detach().clone()
    w0 = head.logits_net.weight.detach().clone()
    assert head.resample_particles().count == len(DEAD)
    for (i, j), t in targets_of(head, w0).items():
        gap = abs(float(head.loc.detach()[i, j] - loc0[i, t]))
        sigma = math.exp(float(log_std0[i, t]))
        assert MIN_JITTER * sigma * 0.999 <= gap <= (1 + MIN_JITTER) * sigma * 1.001
        assert float(head.log_std.detach()[i, j]) == pytest.approx(float(log_std0[i, t].clamp(-20, 2)))
    assert not head.dead_mask().any() and int(head.n_acted) == 0  # statistics reset
    assert int(head.n_resampled) == len(DEAD)


def test_target_mass_is_shared_with_its_copies() -> None:
    """For every state: w_t(before) == w_t(after) + sum of its copies' w(after).

    Tolerance: the dead particles' own mass disappears from the normaliser, so the two
    sides differ by at most that mass (here < 1e-15, the dead logits are -40) plus 1e-6.
    """
    head = make_head()
    act(head)
    probe = th.randn(512, LATENT, generator=th.Generator().manual_seed(7))
    before = weights(head, probe)
    w0 = head.logits_net.weight.detach().clone()
    head.resample_particles()
    after = weights(head, probe)
    copies: dict[tuple[int, int], list[int]] = {}
    for (i, j), t in targets_of(head, w0).items():
        copies.setdefault((i, t), []).append(j)
    for (i, t), js in copies.items():
        dead_mass = before[:, i, [j for (d, j) in DEAD if d == i]].sum(-1)
        shared = after[:, i, [t, *js]].sum(-1)
        assert th.all((shared - before[:, i, t]).abs() <= dead_mass + 1e-6)
        # each of the c + 1 sharers holds the same mass
        th.testing.assert_close(after[:, i, js], after[:, i, [t]].expand(-1, len(js)))
    # the total mass of every dimension stays 1
    th.testing.assert_close(after.sum(-1), th.ones(512, M))


def test_live_particles_are_untouched() -> None:
    head = make_head()
    act(head)
    loc0, log_std0 = head.loc.detach().clone(), head.log_std.detach().clone()
    w0, b0 = head.logits_net.weight.detach().clone(), head.logits_net.bias.detach().clone()
    head.resample_particles()
    picks = targets_of(head, w0)
    for i in range(M):
        for k in range(N):
            if (i, k) in DEAD:
                continue
            assert float(head.loc.detach()[i, k]) == float(loc0[i, k])
            assert float(head.log_std[i, k]) == float(log_std0[i, k])
            assert th.equal(head.logits_net.weight[i * N + k], w0[i * N + k])
            c = sum(1 for (d, _), t in picks.items() if d == i and t == k)
            expected_bias = float(b0[i * N + k]) - math.log(c + 1)
            assert float(head.logits_net.bias[i * N + k]) == pytest.approx(expected_bias, abs=1e-6)


def test_no_resampling_inside_a_gradient_phase_or_outside_learn() -> None:
    """A due resampling waits for the first acting step of the next collection inside ``learn()``."""
    model = PPO("PFPNMlpPolicy", "Pendulum-v1", n_steps=64, batch_size=32, policy_kwargs=dict(resample_interval=1), seed=0)
    policy = model.policy
    head = policy.action_net
    with th.no_grad():
        head.logits_net.bias[3] = -40.0  # particle 3 of the only dimension is dead
    model.learn(64)  # one collection (the statistics see the dead particle), then one gradient phase
    assert head.dead_mask()[0, 3] and int(head.n_resampled) == 0 and head.acted_states == 64
    loc0 = head.loc.detach().clone()
    obs = th.as_tensor(model.env.reset(), dtype=th.float32)
    policy.set_training_mode(False)
    policy(obs)  # a direct call outside learn(): not an acting step
    policy.predict(obs.numpy())  # neither is predict(), stochastic or not
    policy.predict(obs.numpy(), deterministic=True)
    assert int(head.n_resampled) == 0 and th.equal(head.loc, loc0) and head.acted_states == 64
    model.learn(64, reset_num_timesteps=False)  # the first acting step of this collection resamples
    assert int(head.n_resampled) == 1 and not th.equal(head.loc, loc0)


class RolloutConsistency(BaseCallback):
    """At each rollout end the stored log-probs must be those of the current policy."""

    def __init__(self) -> None:
        super().__init__()
        self.max_gap = 0.0
        self.resampled_at: list[int] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buf = self.model.rollout_buffer
        obs = th.as_tensor(buf.observations.reshape(-1, *buf.obs_shape))
        actions = th.as_tensor(buf.actions.reshape(-1, buf.action_dim))
        with th.no_grad():
            _, log_prob, _ = self.model.policy.evaluate_actions(obs, actions)
        gap = (log_prob - th.as_tensor(buf.log_probs.reshape(-1))).abs().max()
        self.max_gap = max(self.max_gap, float(gap))
        self.resampled_at.append(int(self.model.policy.action_net.n_resampled))


def test_resampling_in_ppo_keeps_every_rollout_consistent() -> None:
    model = PPO(
        "PFPNMlpPolicy",
        "Pendulum-v1",
        n_steps=64,
        batch_size=32,
        n_epochs=2,
        policy_kwargs=dict(resample_interval=96),
        seed=0,
    )
    with th.no_grad():
        model.policy.action_net.logits_net.bias[[2, 7]] = -40.0
    callback = RolloutConsistency()
    model.learn(64 * 4, callback=callback)
    assert callback.max_gap < 1e-4
    # 96 acted states are reached during rollout 2; the surgery waits for rollout 3's start.
    assert callback.resampled_at == [0, 0, 2, 2]
    assert th.isfinite(model.policy.action_net.loc).all()


def test_reference_target_rule_may_pick_dead_targets() -> None:
    """``resample_targets="all"`` (the reference's PPO setting) draws among all particles."""
    head = make_head()
    head.resample_targets = "all"
    act(head)
    head.flush_statistics()  # then write over the folded statistics
    with th.no_grad():
        head.weight_sum[0] = th.nn.functional.one_hot(th.tensor(4), N).float()  # only dead (0, 4) has mass
    w0, b0 = head.logits_net.weight.detach().clone(), head.logits_net.bias.detach().clone()
    head.resample_particles()
    # (0, 1) and (0, 4) both chose the dead (0, 4): they share its old row, and its old bias minus log 2
    for j in (1, 4):
        assert th.equal(head.logits_net.weight[j], w0[4])
        assert float(head.logits_net.bias[j]) == pytest.approx(float(b0[4]) - math.log(2), rel=1e-6)
    # with the default "live" rule the same statistics fall back to a uniform draw among live particles
    head2 = make_head()
    act(head2)
    head2.flush_statistics()
    with th.no_grad():
        head2.weight_sum[0] = th.nn.functional.one_hot(th.tensor(4), N).float()
    w0 = head2.logits_net.weight.detach().clone()
    head2.resample_particles()
    assert all(t not in (1, 4) for (i, _), t in targets_of(head2, w0).items() if i == 0)


def test_moments_are_kept_when_reset_is_off() -> None:
    head = make_head()
    head.reset_moments = False
    opt = th.optim.Adam(head.parameters(), lr=1e-3)
    latent = act(head)
    head(latent).logsumexp(-1).sum().backward()
    opt.step()
    before = {id(p): {k: v.clone() for k, v in opt.state[p].items()} for p in head.parameters()}
    head.resample_particles(opt)
    for p in head.parameters():
        for k, v in opt.state[p].items():
            assert th.equal(v, before[id(p)][k])


def test_copy_rewritten_mirrors_the_surgery_into_a_target_head() -> None:
    online, target = make_head(), make_head()
    with th.no_grad():
        for p in target.parameters():
            p.add_(0.01)  # a lagging target differs everywhere
    act(online)
    plan = online.resample_particles()
    untouched = [r for r in range(M * N) if r not in plan.rows]
    before = target.logits_net.weight.detach().clone()
    target.copy_rewritten(online, plan)
    assert th.equal(target.logits_net.weight[plan.rows], online.logits_net.weight[plan.rows])
    assert th.equal(target.logits_net.bias[plan.rows], online.logits_net.bias[plan.rows])
    i, j = plan.entry_index()
    assert th.equal(target.loc[i, j], online.loc[i, j]) and th.equal(target.log_std[i, j], online.log_std[i, j])
    assert th.equal(target.logits_net.weight[untouched], before[untouched])
