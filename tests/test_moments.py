"""Optimizer moments of resampled entries (docs/algorithms/pfpn.md): revived entries get their target's
moments, so their next steps are no larger than with the stale-moment reference; zeroing them
(the old rule) amplifies those steps and is shown to fail the same check."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch as th

from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import ParticleHead, ResamplePlan, even_particles

M, N, LATENT = 2, 6, 8
#: Nearly dead particles: weight about 0.01 everywhere, so their stale moments are small but not zero.
WEAK = [(0, 1), (1, 4)]
PRETRAIN, AFTER = 300, 50


def make_head() -> ParticleHead:
    th.manual_seed(0)
    loc, std = even_particles(np.full(M, -1.0), np.full(M, 1.0), N)
    head = ParticleHead(LATENT, loc, std, resample_interval=1, resample_threshold=0.03)
    with th.no_grad():
        head.logits_net.weight.normal_(0, 0.3)
        head.logits_net.bias.normal_(0, 0.3)
        for i, j in WEAK:
            head.logits_net.weight[i * N + j].zero_()
            head.logits_net.bias[i * N + j] = -4.0
    return head


def batch(step: int) -> tuple[th.Tensor, th.Tensor]:
    g = th.Generator().manual_seed(1000 + step)
    return th.randn(64, LATENT, generator=g), 0.6 * th.randn(64, M, generator=g).clamp(-1.5, 1.5)


def gradient_step(head: ParticleHead, opt: th.optim.Optimizer, step: int) -> None:
    latent, actions = batch(step)
    opt.zero_grad()
    (-ParticleMixture(head(latent), head.loc, head.std).log_prob(actions)).mean().backward()
    opt.step()


def declare_weak_dead(head: ParticleHead) -> None:
    """Act on a batch of states, then make exactly the ``WEAK`` particles dead in the statistics."""
    latent, _ = batch(-1)
    with th.no_grad(), head.tracking():
        head.observe(ParticleMixture(head(latent), head.loc, head.std))
    head.flush_statistics()  # then write over the folded statistics
    with th.no_grad():
        head.weight_max.clamp_min_(0.5)
        for i, j in WEAK:
            head.weight_max[i, j] = 0.0
    assert sorted(map(tuple, th.nonzero(head.dead_mask()).tolist())) == WEAK


def entry_groups(head: ParticleHead, plan: ResamplePlan) -> dict[str, th.Tensor]:
    """The revived entries of every parameter, flattened, ``{name: (k,)}``."""
    rows = th.as_tensor([r for r, s in zip(plan.rows, plan.row_sources, strict=True) if r != s])
    i, j = plan.entry_index()
    return {
        "logits weight": head.logits_net.weight.detach()[rows].flatten().clone(),
        "logits bias": head.logits_net.bias.detach()[rows].clone(),
        "loc": head.loc.detach()[i, j].clone(),
        "log_std": head.log_std.detach()[i, j].clone(),
    }


def steps_after_resampling(optimizer_class: type[th.optim.Optimizer], rule: str) -> dict[str, list[float]]:
    """Per-step update norm of the revived entries over the first ``AFTER`` steps after a resampling.

    :param rule: ``"copy"`` (ours), ``"stale"`` (the reference) or ``"zero"`` (zeroed moments)
    """
    head = make_head()
    opt = optimizer_class(head.parameters(), lr=1e-3)
    for step in range(PRETRAIN):  # a large per-tensor ``step`` and well-filled moments
        gradient_step(head, opt, step)
    declare_weak_dead(head)
    head.reset_moments = rule == "copy"
    th.manual_seed(7)  # the same targets and jitter for every rule
    plan = head.resample_particles(opt)
    if rule == "zero":
        for param in head.parameters():
            for value in opt.state[param].values():
                if value.shape == param.shape:
                    if param is head.loc or param is head.log_std:
                        value[plan.entry_index()] = 0.0
                    else:
                        value[th.as_tensor(plan.rows)] = 0.0
    norms: dict[str, list[float]] = {name: [] for name in entry_groups(head, plan)}
    for step in range(PRETRAIN, PRETRAIN + AFTER):
        before = entry_groups(head, plan)
        gradient_step(head, opt, step)
        for name, value in entry_groups(head, plan).items():
            norms[name].append(float((value - before[name]).norm()))
    return norms


def rms_so_far(steps: list[float]) -> np.ndarray:
    """Root mean square of the first k steps, for k = 1..len(steps)."""
    x = np.asarray(steps) ** 2
    return np.sqrt(np.cumsum(x) / np.arange(1, len(x) + 1))


@pytest.mark.parametrize("optimizer_class", [th.optim.Adam, th.optim.AdamW, th.optim.RMSprop])
def test_revived_entries_step_no_larger_than_with_stale_moments(optimizer_class: type[th.optim.Optimizer]) -> None:
    stale = steps_after_resampling(optimizer_class, "stale")
    ours = steps_after_resampling(optimizer_class, "copy")
    zeroed = steps_after_resampling(optimizer_class, "zero")
    for name in stale:
        # step size over the first k steps (root mean square of steps 1..k), for every k <= 50: a
        # single step of the reference can be ~0 where its momentum changes sign, so steps are not
        # compared one by one
        ratios = rms_so_far(ours[name]) / rms_so_far(stale[name])
        assert ratios.max() <= 1.10, f"{name}: steps 1..{ratios.argmax() + 1} are {ratios.max():.2f}x the stale-moment steps"
    # the check can fail: zeroed moments (the old rule) amplify the first steps
    first = np.array([zeroed[name][0] / stale[name][0] for name in stale])
    assert first.max() > 1.5


def test_copies_get_their_targets_moments_and_targets_keep_theirs() -> None:
    head = make_head()
    opt = th.optim.Adam(head.parameters(), lr=1e-3)
    for step in range(5):
        gradient_step(head, opt, step)
    declare_weak_dead(head)
    before = {p: {k: v.clone() for k, v in opt.state[p].items()} for p in head.parameters()}
    plan = head.resample_particles(opt)
    assert plan.count == len(WEAK)
    for key in ("exp_avg", "exp_avg_sq"):
        for param in (head.logits_net.weight, head.logits_net.bias):
            old, new = before[param][key], opt.state[param][key]
            for row, src in zip(plan.rows, plan.row_sources, strict=True):
                assert th.equal(new[row], old[src])  # a target's own row (row == src) is unchanged
            untouched = [r for r in range(M * N) if r not in plan.rows]
            assert th.equal(new[untouched], old[untouched])
        for param in (head.loc, head.log_std):
            old, new = before[param][key], opt.state[param][key]
            for (i, j), (si, sj) in zip(plan.entries, plan.entry_sources, strict=True):
                assert float(new[i, j]) == float(old[si, sj])
            mask = th.ones(M, N, dtype=th.bool)
            mask[plan.entry_index()] = False
            assert th.equal(new[mask], old[mask])
    assert th.equal(opt.state[head.loc]["step"], before[head.loc]["step"])  # the per-tensor step is shared


def test_reference_rule_leaves_moments_stale() -> None:
    head = make_head()
    head.reset_moments = False
    opt = th.optim.RMSprop(head.parameters(), lr=1e-3, momentum=0.9)
    gradient_step(head, opt, 0)
    declare_weak_dead(head)
    before = copy.deepcopy(opt.state_dict()["state"])
    assert head.resample_particles(opt).count == len(WEAK)
    for index, state in opt.state_dict()["state"].items():
        for key, value in state.items():
            assert th.equal(value, before[index][key])


def test_moment_floor_keeps_weights_bit_identical_and_clears_tiny_moments() -> None:
    """The post-step floor (ParticleHead.floor_moments) zeroes Adam's first moments of the logits
    weight under MOMENT_FLOOR every MOMENT_FLOOR_INTERVAL steps: those left by hidden units that
    died (columns with an exact zero gradient) decay through the subnormal range, which x86 CPUs
    compute slowly. No moment may reach that range between two passes, and the floor must not move
    any weight: 1000 Adam steps with and without it give bit-identical parameters."""
    from sb3_pfpn.common.particle_head import MOMENT_FLOOR, MOMENT_FLOOR_INTERVAL

    subnormal = th.finfo(th.float32).tiny  # the smallest normal float32

    heads = [make_head(), make_head()]
    opts = [th.optim.Adam(h.parameters(), lr=3e-4) for h in heads]
    heads[0].attach_moment_floor(opts[0])
    heads[0].attach_moment_floor(opts[0])  # attached once only
    assert len(opts[0]._optimizer_step_post_hooks) == 1 and not opts[1]._optimizer_step_post_hooks
    dead = slice(0, 3)  # latent units that die after step 50: their weight columns get zero gradients
    tiny_seen = [False, False]  # after a floor pass: a moment under MOMENT_FLOOR
    subnormal_seen = [False, False]  # after any step: a subnormal moment
    for step in range(1000):
        g = th.Generator().manual_seed(step)
        latent, coeff = th.randn(32, LATENT, generator=g), th.randn(32, M * N, generator=g)
        if step >= 50:
            latent[:, dead] = 0.0
        for k, (head, opt) in enumerate(zip(heads, opts, strict=True)):
            opt.zero_grad()
            (head.logits_net(latent) * coeff).sum().backward()
            opt.step()
            exp_avg = opt.state[head.logits_net.weight]["exp_avg"].abs()
            if step % MOMENT_FLOOR_INTERVAL == 0:  # the floor's pass ran after this step
                tiny_seen[k] |= bool(((exp_avg > 0) & (exp_avg < MOMENT_FLOOR)).any())
            subnormal_seen[k] |= bool(((exp_avg > 0) & (exp_avg < subnormal)).any())
    assert tiny_seen == [False, True]  # the floor cleared what the plain run carried
    assert subnormal_seen == [False, True]  # the plain run's moments went subnormal, the floored never
    for floored, plain in zip(heads[0].parameters(), heads[1].parameters(), strict=True):
        assert th.equal(floored, plain)


@pytest.mark.parametrize("algo", ["PPO", "TD3"])
def test_moment_floor_is_attached_when_collecting(algo: str) -> None:
    """Policies attach the floor to the optimizer holding the logits layer at the first collection."""
    import stable_baselines3 as sb3

    if algo == "PPO":
        model = sb3.PPO("PFPNMlpPolicy", "Pendulum-v1", seed=0, n_steps=64, batch_size=32)
    else:
        model = sb3.TD3("PFPNMlpPolicy", "Pendulum-v1", seed=0, learning_starts=10, buffer_size=1000)
    model.learn(70)
    opt = model.policy.optimizer if algo == "PPO" else model.actor.optimizer
    assert getattr(opt, "_sb3_pfpn_moment_floor", False) and len(opt._optimizer_step_post_hooks) == 1


def test_moment_floor_runs_every_interval_steps_and_refuses_a_bad_interval(monkeypatch: pytest.MonkeyPatch) -> None:
    """The pass works on calls 0, I, 2I, ... of the hook and returns at once on the others."""
    import sb3_pfpn.common.particle_head as particle_head

    head = make_head()
    opt = th.optim.Adam(head.parameters(), lr=3e-4)
    head.logits_net(th.randn(4, LATENT)).sum().backward()
    opt.step()  # Adam's state exists; no hook attached: the calls below are the only passes
    exp_avg = opt.state[head.logits_net.weight]["exp_avg"]
    monkeypatch.setattr(particle_head, "MOMENT_FLOOR_INTERVAL", 3)
    cleared = []
    for _ in range(7):
        exp_avg[0, 0] = 1e-35
        head.floor_moments(opt)
        cleared.append(exp_avg[0, 0].item() == 0.0)
    assert cleared == [True, False, False, True, False, False, True]
    for bad in (0, 2.5):
        monkeypatch.setattr(particle_head, "MOMENT_FLOOR_INTERVAL", bad)
        with pytest.raises(ValueError, match=r"MOMENT_FLOOR_INTERVAL must be an integer >= 1 .*\.MOMENT_FLOOR = 0"):
            head.floor_moments(opt)


def test_moment_floor_refuses_what_is_not_an_optimizer() -> None:
    with pytest.raises(TypeError, match=r"needs a torch\.optim\.Optimizer, got dict"):
        make_head().attach_moment_floor({})  # type: ignore[arg-type]
