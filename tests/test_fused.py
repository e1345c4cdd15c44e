"""The fused passes of ``sb3_pfpn.common.fused`` give the values and gradients of the plain autograd
formulas (float64, tight tolerances) and pass ``torch.autograd.gradcheck`` where the function is
differentiable (the straight-through logits gradient is by design not the forward's derivative)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th

from sb3_pfpn.common import fused

B, M, N = 16, 3, 5
TOL = dict(rtol=1e-10, atol=1e-12)


def leaves(state_dependent: bool = False, seed: int = 0) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
    g = th.Generator().manual_seed(seed)
    shape = (B, M, N) if state_dependent else (M, N)
    logits = th.randn(B, M, N, generator=g, dtype=th.float64).requires_grad_(True)
    loc = th.randn(*shape, generator=g, dtype=th.float64).requires_grad_(True)
    log_scale = (0.5 * th.randn(*shape, generator=g, dtype=th.float64) - 0.5).requires_grad_(True)
    x = (1.5 * th.randn(B, M, generator=g, dtype=th.float64)).requires_grad_(True)
    return logits, loc, log_scale, x


def plain_log_prob(logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, x: th.Tensor) -> th.Tensor:
    z = (x.unsqueeze(-1) - loc) / log_scale.exp()
    joint = th.log_softmax(logits, -1) - log_scale - 0.5 * z**2 - 0.5 * math.log(2 * math.pi)
    return th.logsumexp(joint, -1)


def grads(out: th.Tensor, inputs: tuple[th.Tensor, ...], seed: int = 3) -> tuple[th.Tensor, ...]:
    coeff = th.randn(out.shape, generator=th.Generator().manual_seed(seed), dtype=out.dtype)
    return th.autograd.grad((coeff * out).sum(), inputs)


@pytest.mark.parametrize("state_dependent", [False, True])
def test_log_prob_matches_autograd(state_dependent: bool) -> None:
    inputs = leaves(state_dependent)
    ours, plain = fused.mixture_log_prob(*inputs), plain_log_prob(*inputs)
    th.testing.assert_close(ours, plain, **TOL)
    for a, b in zip(grads(ours, inputs), grads(plain, inputs), strict=True):
        th.testing.assert_close(a, b, **TOL)
    assert th.autograd.gradcheck(fused.mixture_log_prob, inputs)


@pytest.mark.parametrize("state_dependent", [False, True])
def test_log_prob_and_entropy_match_autograd(state_dependent: bool) -> None:
    """Both outputs of the one-softmax pass, each with its own upstream gradient, and their sum."""
    inputs = leaves(state_dependent, seed=4)
    log_prob, entropy = fused.mixture_log_prob_and_entropy(*inputs)
    log_w = th.log_softmax(inputs[0], -1)
    plain_entropy = -(log_w.exp() * log_w).sum(-1)
    plain = plain_log_prob(*inputs)
    th.testing.assert_close(log_prob, plain, **TOL)
    th.testing.assert_close(entropy, plain_entropy, **TOL)
    coeff = th.randn(B, M, generator=th.Generator().manual_seed(5), dtype=th.float64)
    ours = th.autograd.grad((coeff * log_prob).sum() - 0.3 * entropy.sum(), inputs)
    ref = th.autograd.grad((coeff * plain).sum() - 0.3 * plain_entropy.sum(), inputs)
    for a, b in zip(ours, ref, strict=True):
        th.testing.assert_close(a, b, **TOL)
    assert th.autograd.gradcheck(fused.mixture_log_prob_and_entropy, inputs)


def test_log_prob_of_a_sample_batch_reduces_broadcast_gradients() -> None:
    """Scoring (S, B, m) points under a (B, m, n) mixture: gradients keep each input's shape."""
    logits, loc, log_scale, _ = leaves(seed=7)
    x = th.randn(4, B, M, dtype=th.float64, requires_grad=True)
    inputs = (logits, loc, log_scale, x)
    ours, plain = fused.mixture_log_prob(*inputs), plain_log_prob(*inputs)
    th.testing.assert_close(ours, plain, **TOL)
    for a, b in zip(grads(ours, inputs), grads(plain, inputs), strict=True):
        th.testing.assert_close(a, b, **TOL)


def test_log_prob_far_from_every_particle_is_finite() -> None:
    logits, loc, log_scale, _ = leaves()
    x = th.full((B, M), 1e4, dtype=th.float64, requires_grad=True)
    lp = fused.mixture_log_prob(logits, loc, log_scale, x)
    assert th.isfinite(lp).all()
    for g in th.autograd.grad(lp.sum(), (logits, loc, log_scale, x)):
        assert th.isfinite(g).all()


def test_entropy_matches_autograd() -> None:
    logits = leaves()[0]
    log_w = th.log_softmax(logits, -1)
    plain = -(log_w.exp() * log_w).sum(-1)
    ours = fused.weight_entropy(logits)
    th.testing.assert_close(ours, plain, **TOL)
    th.testing.assert_close(grads(ours, (logits,))[0], grads(plain, (logits,))[0], **TOL)
    assert th.autograd.gradcheck(fused.weight_entropy, (logits,))


def plain_straight_through(
    logits: th.Tensor, loc: th.Tensor, scale: th.Tensor, shape: th.Size, temperature: float, squash: bool
) -> tuple[th.Tensor, th.Tensor]:
    """The formulation the fused pass replaces (same draws in the same order)."""
    u = th.rand(shape, dtype=logits.dtype).clamp_min_(th.finfo(logits.dtype).tiny)
    scores = logits - (-u.log()).log()
    k = scores.argmax(-1, keepdim=True)
    x_all = th.addcmul(loc.expand(shape), scale.expand(shape), th.randn(shape, dtype=logits.dtype))
    x = x_all.gather(-1, k).squeeze(-1)
    action = th.tanh(x) if squash else x
    y = th.softmax(scores / temperature, -1)
    f_all = (th.tanh(x_all) if squash else x_all).detach()
    soft = (y * f_all).sum(-1)
    soft = soft - soft.detach()
    jac = (1 - action.detach() ** 2).clamp_min(1e-6) if squash else 1.0
    return action + soft, x + soft / jac


@pytest.mark.parametrize(
    ("squash", "temperature", "state_dependent", "sample_shape"),
    [
        (True, 1.0, False, ()),
        (True, 0.5, False, ()),
        (False, 1.0, False, ()),
        (True, 1.0, True, ()),
        (True, 2.0, False, (4,)),
    ],
)
def test_straight_through_sample_matches_autograd(
    squash: bool, temperature: float, state_dependent: bool, sample_shape: tuple[int, ...]
) -> None:
    logits, loc, log_scale, _ = leaves(state_dependent, seed=1)
    shape = th.Size(sample_shape) + logits.shape
    th.manual_seed(11)
    ours = fused.straight_through_sample(logits, loc, log_scale.exp(), shape, temperature, squash)
    th.manual_seed(11)
    plain = plain_straight_through(logits, loc, log_scale.exp(), shape, temperature, squash)
    for a, b in zip(ours, plain, strict=True):
        th.testing.assert_close(a, b, **TOL)
    inputs = (logits, loc, log_scale)
    out_ours = ours[0] + 0.7 * ours[1]  # both outputs carry gradients
    out_plain = plain[0] + 0.7 * plain[1]
    for a, b in zip(grads(out_ours, inputs), grads(out_plain, inputs), strict=True):
        th.testing.assert_close(a, b, **TOL)


def test_straight_through_sample_particle_gradients_pass_gradcheck() -> None:
    logits, loc, log_scale, _ = leaves(seed=2)

    def draw(loc: th.Tensor, scale: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        th.manual_seed(5)  # the same draw at every evaluation
        return fused.straight_through_sample(logits.detach(), loc, scale, logits.shape, 1.0, True)

    assert th.autograd.gradcheck(draw, (loc, log_scale.exp().detach().requires_grad_(True)))


@pytest.mark.parametrize("squash", [True, False])
def test_straight_through_mode_matches_autograd(squash: bool) -> None:
    logits, loc, _, _ = leaves(seed=4)
    ours = fused.straight_through_mode(logits, loc, squash)
    f = (th.tanh(loc) if squash else loc).expand(logits.shape)
    selected = f.gather(-1, logits.argmax(-1, keepdim=True)).squeeze(-1)
    soft = (th.softmax(logits, -1) * f.detach()).sum(-1)
    plain = selected + (soft - soft.detach())
    th.testing.assert_close(ours, plain, **TOL)
    for a, b in zip(grads(ours, (logits, loc)), grads(plain, (logits, loc)), strict=True):
        th.testing.assert_close(a, b, **TOL)


# ----- SAC's one-pass draw and density (particle-major layout) ------------------------------------


def plain_squashed_sample_log_prob(
    logits: th.Tensor, loc: th.Tensor, log_scale: th.Tensor, temperature: float, u: th.Tensor, eps: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """The two-call formulation (straight-through draw, then the exact density) on the same noise."""
    # the noise is (n, m, B): back to (*batch, m, n)
    u = u.permute(2, 1, 0).reshape(logits.shape)
    eps = eps.permute(2, 1, 0).reshape(logits.shape)
    scores = logits - (-u.log()).log()
    k = scores.argmax(-1, keepdim=True)
    x_all = loc + log_scale.exp() * eps
    x = x_all.gather(-1, k).squeeze(-1)
    action = th.tanh(x)
    soft = (th.softmax(scores / temperature, -1) * th.tanh(x_all).detach()).sum(-1)
    soft = soft - soft.detach()
    action, x = action + soft, x + soft / (1 - action.detach() ** 2).clamp_min(1e-6)
    log_det = 2 * (math.log(2) - x - th.nn.functional.softplus(-2 * x))
    return action, (plain_log_prob(logits, loc, log_scale, x) - log_det).sum(-1)


@pytest.mark.parametrize(("temperature", "batch"), [(1.0, (B,)), (0.5, (B,)), (1.0, (2, 4))])
def test_squashed_sample_log_prob_matches_the_two_calls(temperature: float, batch: tuple[int, ...]) -> None:
    logits, loc, log_scale, _ = leaves(seed=8)
    logits = logits.detach()[: math.prod(batch)].reshape(*batch, M, N).requires_grad_(True)
    noise = fused.particle_major_noise(math.prod(batch), M, N, th.float64)
    ours = fused.squashed_sample_log_prob(logits, loc, log_scale, temperature, noise=noise)
    plain = plain_squashed_sample_log_prob(logits, loc, log_scale, temperature, *noise)
    assert ours[0].shape == (*batch, M) and ours[1].shape == batch
    inputs = (logits, loc, log_scale)
    for a, b in zip(ours, plain, strict=True):
        th.testing.assert_close(a, b, **TOL)
    # both outputs carry gradients (SAC: the action into the critic, the log-density into the loss)
    out_ours = ours[0].sum(-1) + 0.7 * ours[1]
    out_plain = plain[0].sum(-1) + 0.7 * plain[1]
    for a, b in zip(grads(out_ours, inputs), grads(out_plain, inputs), strict=True):
        th.testing.assert_close(a, b, **TOL)


def test_squashed_sample_log_prob_draws_its_documented_noise() -> None:
    logits, loc, log_scale, _ = leaves(seed=9)
    th.manual_seed(4)
    drawn = fused.squashed_sample_log_prob(logits, loc, log_scale)
    th.manual_seed(4)
    replayed = fused.squashed_sample_log_prob(logits, loc, log_scale, noise=fused.particle_major_noise(B, M, N, th.float64))
    for a, b in zip(drawn, replayed, strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=0)


def test_squashed_sample_log_prob_particle_gradients_pass_gradcheck() -> None:
    """For fixed noise and logits the draw is a smooth function of the particles: true derivatives."""
    logits, loc, log_scale, _ = leaves(seed=10)
    noise = fused.particle_major_noise(B, M, N, th.float64)

    def draw(loc: th.Tensor, log_scale: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return fused.squashed_sample_log_prob(logits.detach().requires_grad_(True), loc, log_scale, noise=noise)

    assert th.autograd.gradcheck(draw, (loc, log_scale))


def test_squashed_sample_log_prob_backward_can_run_twice() -> None:
    """No saved tensor is written in place: a retained graph gives the same gradients again."""
    logits, loc, log_scale, _ = leaves(seed=12)
    action, log_prob = fused.squashed_sample_log_prob(logits, loc, log_scale)
    out = action.sum() + log_prob.sum()
    first = th.autograd.grad(out, (logits, loc, log_scale), retain_graph=True)
    second = th.autograd.grad(out, (logits, loc, log_scale))
    for a, b in zip(first, second, strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=0)


def test_squashed_sample_log_prob_rejects_state_dependent_particles() -> None:
    logits, loc, log_scale, _ = leaves(state_dependent=True)
    with pytest.raises(ValueError, match="state-independent"):
        fused.squashed_sample_log_prob(logits, loc, log_scale)


def test_squashed_sample_log_prob_nograd_is_the_mixtures_draw_and_density() -> None:
    """The inverse-CDF draw of ``ParticleMixture.sample`` on the same uniforms, scored by ``log_prob``."""
    from sb3_pfpn.common.mixture import ParticleMixture

    logits, loc, log_scale, _ = (t.detach() for t in leaves(seed=13))
    u, eps = th.rand(B, M, dtype=th.float64), th.randn(B, M, dtype=th.float64)
    action, log_prob = fused.squashed_sample_log_prob_nograd(logits, loc, log_scale, noise=(u, eps))
    k = th.searchsorted(th.softmax(logits, -1).cumsum(-1).contiguous(), u.unsqueeze(-1)).clamp_max(N - 1)
    x = loc.expand(B, M, N).gather(-1, k).squeeze(-1) + log_scale.exp().expand(B, M, N).gather(-1, k).squeeze(-1) * eps
    mixture = ParticleMixture(logits, loc, log_scale.exp(), squash=True)
    th.testing.assert_close(action, th.tanh(x), **TOL)
    th.testing.assert_close(log_prob, mixture.log_prob_from_pre_tanh(x), **TOL)
    assert not action.requires_grad and not log_prob.requires_grad


@pytest.mark.parametrize("grad", [True, False])
def test_log_density_is_minus_inf_not_nan_where_every_particle_underflows(grad: bool) -> None:
    """At x ~ 1e20 in float32 every particle's z^2 overflows: torch's mixture says -inf, and so do
    the fused pass (with gradients) and the no-gradient score."""
    from torch.distributions import Categorical, MixtureSameFamily, Normal

    from sb3_pfpn.common.mixture import ParticleMixture

    logits = th.randn(4, 2, 5, generator=th.Generator().manual_seed(0))
    loc, log_scale = th.linspace(-1, 1, 5).expand(2, 5), th.full((2, 5), -1.0)
    x = th.full((4, 2), 1e20)
    reference = MixtureSameFamily(Categorical(logits=logits), Normal(loc, log_scale.exp())).log_prob(x)
    assert th.all(reference == -th.inf)
    mixture = ParticleMixture(logits.requires_grad_(grad), loc, log_scale.exp(), log_scale=log_scale)
    with th.set_grad_enabled(grad):
        got = mixture.log_prob(x)
    assert th.all(got == -th.inf), got
    assert th.all(fused.mixture_log_prob(logits, loc, log_scale, x) == -th.inf)
    # finite points are unchanged by the guard
    near = th.zeros(4, 2)
    expected = MixtureSameFamily(Categorical(logits=logits.detach()), Normal(loc, log_scale.exp())).log_prob(near)
    with th.set_grad_enabled(grad):
        np.testing.assert_allclose(mixture.log_prob(near).detach().numpy(), expected.sum(-1).numpy(), rtol=1e-5)
