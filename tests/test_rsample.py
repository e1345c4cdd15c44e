"""Reparameterised sampling (Gumbel-softmax straight-through), the deterministic ST actor, and the KL."""

from __future__ import annotations

import torch as th
import torch.nn.functional as F
from torch.distributions import kl_divergence

from sb3_pfpn.common.mixture import ParticleMixture

B, M, N = 64, 3, 6


def leaves(seed: int = 0) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    g = th.Generator().manual_seed(seed)
    logits = (th.randn(B, M, N, generator=g, dtype=th.float64)).requires_grad_(True)
    loc = (th.randn(M, N, generator=g, dtype=th.float64)).requires_grad_(True)
    log_std = (th.rand(M, N, generator=g, dtype=th.float64) - 1.0).requires_grad_(True)
    return logits, loc, log_std


def replay_noise(seed: int) -> tuple[th.Tensor, th.Tensor]:
    """The noise rsample draws, in its order: Gumbel noise -log(-log U), then the particles' eps."""
    th.manual_seed(seed)
    gumbel = -(-th.rand(B, M, N, dtype=th.float64).log()).log()
    eps = th.randn(B, M, N, dtype=th.float64)
    return gumbel, eps


def test_forward_is_the_tanh_of_the_selected_particle_sample() -> None:
    logits, loc, log_std = leaves()
    dist = ParticleMixture(logits, loc, log_std.exp(), squash=True)
    th.manual_seed(5)
    action, pre_tanh = dist.rsample_with_pre_tanh()
    gumbel, eps = replay_noise(5)
    k = (logits + gumbel).argmax(-1, keepdim=True)
    x_sel = th.addcmul(loc, log_std.exp(), eps).gather(-1, k).squeeze(-1)
    assert th.equal(action.detach(), th.tanh(x_sel).detach())
    th.testing.assert_close(pre_tanh.detach(), x_sel.detach(), rtol=0, atol=1e-12)
    assert action.abs().max() <= 1.0


def test_gradients_reach_logits_means_and_stds() -> None:
    logits, loc, log_std = leaves()
    dist = ParticleMixture(logits, loc, log_std.exp(), squash=True)
    action, pre_tanh = dist.rsample_with_pre_tanh()
    (action.sum() + dist.log_prob_from_pre_tanh(pre_tanh).sum()).backward()
    for t in (logits, loc, log_std):
        assert t.grad is not None and th.isfinite(t.grad).all() and t.grad.abs().sum() > 0


def test_straight_through_gradient_is_the_soft_mixture_gradient() -> None:
    """d(c . a)/d logits equals autograd's gradient of the soft mixture sum_k y_k tanh(x_k) on the
    same noise; d a / d x_k is h_k (1 - tanh^2 x_k) for the particles."""
    logits, loc, log_std = leaves(1)
    coeff = th.randn(B, M, dtype=th.float64)
    th.manual_seed(9)
    action = ParticleMixture(logits, loc, log_std.exp(), squash=True).rsample()
    g_logits, g_loc = th.autograd.grad((coeff * action).sum(), (logits, loc))

    gumbel, eps = replay_noise(9)
    y = F.softmax(logits + gumbel, dim=-1)
    x_all = loc + log_std.exp() * eps
    soft = (y * th.tanh(x_all).detach()).sum(-1)
    (expected_logits,) = th.autograd.grad((coeff * soft).sum(), (logits,))
    th.testing.assert_close(g_logits, expected_logits)

    h = F.one_hot((logits + gumbel).argmax(-1), N).double()
    expected_loc = (coeff.unsqueeze(-1) * h * (1 - th.tanh(x_all) ** 2)).sum(0).detach()
    th.testing.assert_close(g_loc, expected_loc)


def test_pre_tanh_gradient_is_that_of_atanh_of_the_action() -> None:
    logits, loc, log_std = leaves(2)
    th.manual_seed(3)
    action, pre_tanh = ParticleMixture(logits, loc, log_std.exp(), squash=True).rsample_with_pre_tanh()
    coeff = th.randn(B, M, dtype=th.float64)
    g_x = th.autograd.grad((coeff * pre_tanh).sum(), (logits,), retain_graph=True)[0]
    g_a = th.autograd.grad((coeff / (1 - action.detach() ** 2) * action).sum(), (logits,))[0]
    th.testing.assert_close(g_x, g_a)


def test_samples_are_exact_categorical_draws() -> None:
    """The hard forward picks particle k with probability w_k (frequency test, fixed seed)."""
    logits = th.tensor([[[2.0, 0.0, -1.0, 0.5]]]).expand(20_000, 1, 4).contiguous()
    loc = th.tensor([[-3.0, -1.0, 1.0, 3.0]])
    dist = ParticleMixture(logits, loc, th.full((1, 4), 1e-3))
    th.manual_seed(0)
    a = dist.rsample().squeeze(-1)
    freq = th.stack([((a - v).abs() < 0.1).float().mean() for v in loc[0]])
    th.testing.assert_close(freq, F.softmax(logits[0, 0], -1), atol=0.012, rtol=0)


def test_no_grad_draws_follow_the_same_law() -> None:
    """Without autograd the relaxation is skipped (a plain draw); the law is the same."""
    logits = th.tensor([[[2.0, 0.0, -1.0, 0.5]]]).expand(20_000, 1, 4).contiguous().requires_grad_(True)
    loc = th.tensor([[-3.0, -1.0, 1.0, 3.0]])
    dist = ParticleMixture(logits, loc, th.full((1, 4), 1e-3))
    th.manual_seed(0)
    with_grad = dist.rsample_with_pre_tanh()[0].detach().squeeze(-1)
    with th.no_grad():
        without = dist.rsample_with_pre_tanh()[0].squeeze(-1)
    assert not without.requires_grad
    for v in loc[0]:
        th.testing.assert_close(
            ((with_grad - v).abs() < 0.1).float().mean(), ((without - v).abs() < 0.1).float().mean(), atol=0.015, rtol=0
        )


def test_temperature_changes_only_the_gradient_sharpness() -> None:
    logits, loc, log_std = leaves(3)
    dist = ParticleMixture(logits, loc, log_std.exp(), squash=True)
    th.manual_seed(1)
    a1 = dist.rsample_with_pre_tanh(temperature=1.0)[0]
    th.manual_seed(1)
    a2 = dist.rsample_with_pre_tanh(temperature=0.3)[0]
    assert th.equal(a1.detach(), a2.detach())  # argmax of (logits + g) / tau does not depend on tau


def test_deterministic_straight_through() -> None:
    logits, loc, log_std = leaves(4)
    dist = ParticleMixture(logits, loc, log_std.exp(), squash=True)
    action = dist.deterministic_st()
    assert th.equal(action.detach(), dist.mode.detach())
    coeff = th.randn(B, M, dtype=th.float64)
    g_logits, g_loc = th.autograd.grad((coeff * action).sum(), (logits, loc))
    soft = (F.softmax(logits, -1) * th.tanh(loc).detach()).sum(-1)
    th.testing.assert_close(g_logits, th.autograd.grad((coeff * soft).sum(), (logits,))[0])
    h = F.one_hot(logits.argmax(-1), N).double()
    th.testing.assert_close(g_loc, (coeff.unsqueeze(-1) * h * (1 - th.tanh(loc) ** 2)).sum(0).detach())


def test_kl_is_an_upper_bound_zero_at_equality_with_psd_hessian() -> None:
    logits, loc, log_std = (t.detach() for t in leaves(5))
    p = ParticleMixture(logits, loc, log_std.exp())
    q = ParticleMixture(logits + 0.3 * th.randn_like(logits), loc + 0.1, log_std.exp() * 1.2)
    bound = kl_divergence(p, q)
    th.manual_seed(0)
    x = p.sample(th.Size([20_000]))
    monte_carlo = (p.log_prob(x) - q.log_prob(x)).mean(0)
    assert bound.shape == (B,)
    assert th.all(bound >= monte_carlo - 0.01)  # the bound is never below the true KL (MC error 0.01)
    assert th.all(kl_divergence(p, p) == 0)
    # at equality the gradient vanishes and the Hessian (in the particle means) is PSD
    mu = loc.clone().requires_grad_(True)

    def kl_of(mu_: th.Tensor) -> th.Tensor:
        return kl_divergence(ParticleMixture(logits, mu_, log_std.exp()), ParticleMixture(logits, loc, log_std.exp())).mean()

    (grad,) = th.autograd.grad(kl_of(mu), (mu,))
    assert grad.abs().max() == 0
    hessian = th.autograd.functional.hessian(kl_of, mu).reshape(M * N, M * N)
    assert th.linalg.eigvalsh(hessian).min() > -1e-10


def test_kl_is_the_same_for_squashed_mixtures() -> None:
    logits, loc, log_std = (t.detach() for t in leaves(6))
    p, q = ParticleMixture(logits, loc, log_std.exp()), ParticleMixture(logits * 0.5, loc, log_std.exp())
    ps, qs = (ParticleMixture(d.logits, d.loc, d.scale, squash=True) for d in (p, q))
    th.testing.assert_close(kl_divergence(ps, qs), kl_divergence(p, q))


def _both(dist: ParticleMixture, seed: int) -> tuple[tuple[th.Tensor, th.Tensor], tuple[th.Tensor, th.Tensor]]:
    """``rsample_and_log_prob`` and the two calls it stands for, each after ``th.manual_seed(seed)``."""
    th.manual_seed(seed)
    fused_pair = dist.rsample_and_log_prob()
    th.manual_seed(seed)
    action, pre_tanh = dist.rsample_with_pre_tanh()
    score = dist.log_prob_from_pre_tanh(pre_tanh) if dist.squash else dist.log_prob_pre_tanh(pre_tanh).sum(-1)
    return fused_pair, (action, score)


def test_rsample_and_log_prob_scores_its_draw_with_the_exact_density() -> None:
    logits, loc, log_std = leaves(3)
    dist = ParticleMixture(logits, loc, log_std.exp(), squash=True, log_scale=log_std)
    th.manual_seed(2)
    action, log_prob = dist.rsample_and_log_prob()
    assert action.shape == (B, M) and log_prob.shape == (B,)
    inside = (action.abs() < 0.999).all(-1)  # away from the atanh clamp
    th.testing.assert_close(log_prob[inside], dist.log_prob(action)[inside].detach(), rtol=1e-8, atol=1e-8)
    (action.sum() + log_prob.sum()).backward()
    for t in (logits, loc, log_std):
        assert t.grad is not None and th.isfinite(t.grad).all() and t.grad.abs().sum() > 0


def test_rsample_and_log_prob_uses_the_two_calls_where_the_fused_pass_does_not_apply() -> None:
    logits, loc, log_std = leaves(4)
    unsquashed = ParticleMixture(logits, loc, log_std.exp())
    state_dependent = ParticleMixture(logits, loc.expand(B, M, N), log_std.exp().expand(B, M, N), squash=True)
    for dist in (unsquashed, state_dependent):
        ours, plain = _both(dist, seed=6)
        for a, b in zip(ours, plain, strict=True):
            assert th.equal(a, b)


def test_rsample_and_log_prob_without_gradients_is_one_pass_with_the_same_draw_as_sample() -> None:
    """Under ``no_grad`` it draws as a large ``sample()`` (one uniform, then one normal per dimension)."""
    logits, loc, log_std = (t.detach() for t in leaves(5))
    logits = th.cat([logits, logits.flip(0)])  # 2 * 64 * 3 * 6 values: sample() gathers before drawing normals
    dist = ParticleMixture(logits, loc, log_std.exp(), squash=True, log_scale=log_std)
    th.manual_seed(8)
    action, log_prob = dist.rsample_and_log_prob()
    th.manual_seed(8)
    sampled = dist.sample()
    th.testing.assert_close(action, sampled, rtol=0, atol=1e-12)
    th.testing.assert_close(log_prob, dist.log_prob_from_pre_tanh(th.atanh(sampled)), rtol=1e-8, atol=1e-8)
