"""The mixture's mathematics: normalisation, agreement with torch, sampling, mode, safety."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from scipy import stats
from torch.distributions import Categorical, Independent, MixtureSameFamily, Normal

from sb3_pfpn.common import mixture as mixture_module
from sb3_pfpn.common.mixture import ParticleMixture, tanh_log_det_jacobian


def random_params(batch: int, m: int, n: int, seed: int = 0) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    g = th.Generator().manual_seed(seed)
    logits = th.randn(batch, m, n, generator=g, dtype=th.float64) * 2
    loc = th.randn(m, n, generator=g, dtype=th.float64)
    scale = th.rand(m, n, generator=g, dtype=th.float64) * 0.5 + 0.1
    return logits, loc, scale


@pytest.mark.parametrize("squash", [False, True])
def test_density_integrates_to_one(squash: bool) -> None:
    logits, loc, scale = random_params(1, 1, 5)
    dist = ParticleMixture(logits, loc, scale, squash=squash)
    if squash:
        # Integrate over (-1, 1) in the pre-tanh variable: a = tanh(x), da = (1 - tanh^2) dx.
        x = th.linspace(-12, 12, 400_001, dtype=th.float64)
        a = th.tanh(x)
        integrand = dist.log_prob_from_pre_tanh(x.view(-1, 1)).exp() * tanh_log_det_jacobian(x).exp()
        total = th.trapezoid(integrand, x)
        # And directly on a fine grid of a inside (-1, 1), where the density is bounded here.
        a_grid = th.linspace(-0.999, 0.999, 400_001, dtype=th.float64)
        direct = th.trapezoid(dist.log_prob(a_grid.view(-1, 1)).exp(), a_grid)
        assert abs(float(direct) - 1.0) < 2e-3
        assert a.min() > -1 and a.max() < 1
    else:
        x = th.linspace(-15, 15, 400_001, dtype=th.float64)
        total = th.trapezoid(dist.log_prob(x.view(-1, 1)).exp(), x)
    assert abs(float(total) - 1.0) < 1e-6


def test_matches_torch_mixture_same_family() -> None:
    logits, loc, scale = random_params(16, 3, 7, seed=1)
    ours = ParticleMixture(logits, loc, scale)
    ref = Independent(MixtureSameFamily(Categorical(logits=logits), Normal(loc.expand_as(logits), scale.expand_as(logits))), 1)
    values = th.randn(16, 3, dtype=th.float64) * 2
    th.testing.assert_close(ours.log_prob(values), ref.log_prob(values), rtol=1e-10, atol=1e-10)
    assert ours.batch_shape == ref.batch_shape and ours.event_shape == ref.event_shape
    th.testing.assert_close(ours.mean, ref.mean)
    th.testing.assert_close(ours.variance, ref.variance)


def test_squashed_log_prob_is_change_of_variables() -> None:
    logits, loc, scale = random_params(8, 2, 5, seed=2)
    plain = ParticleMixture(logits, loc, scale)
    squashed = ParticleMixture(logits, loc, scale, squash=True)
    x = th.randn(8, 2, dtype=th.float64)
    expected = plain.log_prob(x) - th.log(1 - th.tanh(x) ** 2).sum(-1)
    th.testing.assert_close(squashed.log_prob_from_pre_tanh(x), expected)
    th.testing.assert_close(squashed.log_prob(th.tanh(x)), expected, rtol=1e-6, atol=1e-6)


def mixture_cdf(x: np.ndarray, w: np.ndarray, loc: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return (w[None, :] * stats.norm.cdf((x[:, None] - loc[None, :]) / scale[None, :])).sum(-1)


@pytest.mark.parametrize("squash", [False, True])
@pytest.mark.parametrize("gather_first", [True, False])
def test_samples_follow_the_density(squash: bool, gather_first: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Chi-square goodness of fit of 200k samples against the mixture CDF (fixed seed), on both
    draw paths: gather the chosen particles first (large draws) or draw every particle (small ones)."""
    if not gather_first:
        monkeypatch.setattr(mixture_module, "_GATHER_FIRST_NUMEL", 10**9)
    logits, loc, scale = random_params(1, 1, 4, seed=3)
    dist = ParticleMixture(logits.float(), loc.float(), scale.float(), squash=squash)
    th.manual_seed(0)
    samples = dist.sample(th.Size([200_000])).squeeze().double().numpy()
    w = th.softmax(logits[0, 0], -1).numpy()
    x = np.arctanh(np.clip(samples, -1 + 1e-12, 1 - 1e-12)) if squash else samples
    edges = np.quantile(x, np.linspace(0, 1, 41))[1:-1]  # 40 bins of data-driven edges
    cdf = mixture_cdf(edges, w, loc[0].numpy(), scale[0].numpy())
    expected = np.diff(np.concatenate([[0.0], cdf, [1.0]])) * len(x)
    observed = np.bincount(np.searchsorted(edges, x), minlength=40)
    assert observed.sum() == expected.sum().round()
    _, p_value = stats.chisquare(observed, expected)
    assert p_value > 1e-3
    if squash:
        assert np.all(np.abs(samples) <= 1.0)


def test_a_wrong_density_fails_the_fit() -> None:
    """The goodness-of-fit check has power: samples from shifted particles are rejected."""
    logits, loc, scale = random_params(1, 1, 4, seed=3)
    th.manual_seed(0)
    samples = ParticleMixture(logits, loc + 0.05, scale).sample(th.Size([200_000])).squeeze().numpy()
    w = th.softmax(logits[0, 0], -1).numpy()
    edges = np.quantile(samples, np.linspace(0, 1, 41))[1:-1]
    cdf = mixture_cdf(edges, w, loc[0].numpy(), scale[0].numpy())
    expected = np.diff(np.concatenate([[0.0], cdf, [1.0]])) * len(samples)
    observed = np.bincount(np.searchsorted(edges, samples), minlength=40)
    assert stats.chisquare(observed, expected)[1] < 1e-6


@pytest.mark.parametrize("squash", [False, True])
def test_mode_is_the_highest_weight_particle(squash: bool) -> None:
    logits, loc, scale = random_params(32, 4, 6, seed=4)
    dist = ParticleMixture(logits, loc, scale, squash=squash)
    expected = th.empty(32, 4, dtype=th.float64)
    for b in range(32):
        for i in range(4):
            expected[b, i] = loc[i, int(logits[b, i].argmax())]
    th.testing.assert_close(dist.mode, th.tanh(expected) if squash else expected)


def test_weight_entropy_is_the_categorical_entropy() -> None:
    logits, loc, scale = random_params(5, 3, 4, seed=5)
    dist = ParticleMixture(logits, loc, scale)
    th.testing.assert_close(dist.weight_entropy(), Categorical(logits=logits).entropy().sum(-1))


@pytest.mark.parametrize("squash", [False, True])
def test_far_actions_are_finite_with_finite_gradients(squash: bool) -> None:
    logits, loc, scale = random_params(4, 2, 5, seed=6)
    logits, loc, scale = (t.float().requires_grad_(True) for t in (logits, loc, scale))
    dist = ParticleMixture(logits, loc, scale.clamp_min(0.05), squash=squash)
    if squash:
        x = th.tensor([[1e3, -1e3]] * 4)
        lp = dist.log_prob_from_pre_tanh(x)
        lp_clamped = dist.log_prob(th.tensor([[1.0, -1.0]] * 4))  # on the boundary: clamped before atanh
        assert th.isfinite(lp_clamped).all()
    else:
        lp = dist.log_prob(th.tensor([[1e3, -1e3]] * 4))
    assert th.isfinite(lp).all()
    lp.sum().backward()
    for t in (logits, loc, scale):
        assert t.grad is not None and th.isfinite(t.grad).all()
    assert th.isfinite(logits.grad).all() and logits.grad.abs().sum() > 0


@pytest.mark.parametrize("n_samples", [50, 500])  # 50: every particle drawn; 500: gather first
def test_state_dependent_particles_sample_from_their_own_row(n_samples: int) -> None:
    """Batched ``loc``/``scale`` (not the PFPN case, but supported) pick from their own batch row."""
    logits = th.zeros(3, 2, 4)
    loc = th.arange(24, dtype=th.float32).view(3, 2, 4) * 10
    dist = ParticleMixture(logits, loc, th.full((3, 2, 4), 1e-4))
    samples = dist.sample(th.Size([n_samples]))
    assert samples.shape == (n_samples, 3, 2)
    nearest = (samples.unsqueeze(-1) - loc).abs().amin(-1)
    assert nearest.max() < 1e-2


@pytest.mark.parametrize("squash", [False, True])
def test_acting_log_prob_path_matches_the_gradient_path(squash: bool) -> None:
    """Without gradients log_prob takes a shorter path (cached weights, logsumexp); same values,
    far actions included."""
    g = th.Generator().manual_seed(3)
    logits = th.randn(64, 5, 7, generator=g, requires_grad=True)
    loc = th.randn(5, 7, generator=g, requires_grad=True)
    log_scale = (0.3 * th.randn(5, 7, generator=g) - 1.0).requires_grad_()
    mixture = ParticleMixture(logits, loc, log_scale.exp(), squash=squash, log_scale=log_scale)
    x = mixture.sample() if squash else th.cat([mixture.sample()[:60], th.full((4, 5), 40.0)])
    with_grad = mixture.log_prob(x)
    assert with_grad.requires_grad
    with th.no_grad():
        without = ParticleMixture(logits, loc, log_scale.exp(), squash=squash, log_scale=log_scale).log_prob(x)
    assert not without.requires_grad
    th.testing.assert_close(without, with_grad.detach(), rtol=1e-5, atol=1e-4)


def _torch_mixture(logits: th.Tensor, loc: th.Tensor, scale: th.Tensor) -> Independent:
    components = Normal(loc.expand(logits.shape), scale.expand(logits.shape))
    return Independent(MixtureSameFamily(Categorical(logits=logits), components), 1)


@pytest.mark.parametrize("mode", [th.no_grad, th.inference_mode])
def test_draw_without_gradients_is_scored_when_drawn(mode: type) -> None:
    """SB3's forward samples, then scores the sample: the score comes from the draw's pass, is exact,
    and is not reused for another tensor or for the sample after an in-place change."""
    logits, loc, scale = random_params(32, 4, 6, seed=5)
    with mode():
        mixture = ParticleMixture(logits, loc, scale)
        action = mixture.sample_scored()
        scored = mixture.log_prob(action)
        assert mixture.log_prob(action) is scored
        th.testing.assert_close(scored, _torch_mixture(logits, loc, scale).log_prob(action))
        other = action.clone()
        assert mixture.log_prob(other) is not scored
        th.testing.assert_close(mixture.log_prob(other), scored)
    if mode is th.no_grad:  # inference tensors cannot change in place
        with th.no_grad():
            action.add_(0.5)
            moved = mixture.log_prob(action)
        th.testing.assert_close(moved, _torch_mixture(logits, loc, scale).log_prob(action))
        assert not th.allclose(moved, scored)


def test_draw_with_gradients_enabled_is_scored_with_gradients() -> None:
    logits, loc, scale = random_params(8, 3, 5, seed=6)
    logits.requires_grad_()
    mixture = ParticleMixture(logits, loc, scale)
    action = mixture.sample_scored()
    log_prob = mixture.log_prob(action)
    assert mixture._scored is None and log_prob.requires_grad and not action.requires_grad
    th.testing.assert_close(log_prob, _torch_mixture(logits, loc, scale).log_prob(action))


def test_scored_draw_is_sample_and_its_score_and_refuses_mismatched_shapes() -> None:
    logits, loc, scale = random_params(6, 3, 5, seed=9)
    mixture = ParticleMixture(logits, loc, scale)
    th.manual_seed(12)
    with th.no_grad():
        action, log_prob = mixture_module.scored_draw(mixture.log_weights, mixture.weights, loc, scale, scale.log())
        th.manual_seed(12)
        th.testing.assert_close(action, mixture.sample(), rtol=0, atol=0)
    th.testing.assert_close(log_prob, _torch_mixture(logits, loc, scale).log_prob(action))
    with pytest.raises(ValueError, match=r"n = 5 on their last axis; got .* loc \(3, 4\)"):
        mixture_module.scored_draw(mixture.log_weights, mixture.weights, loc[:, :4], scale, scale.log())
    with pytest.raises(ValueError, match="log_weights and weights of one shape"):
        mixture_module.scored_draw(mixture.log_weights[:2], mixture.weights, loc, scale, scale.log())


def test_small_and_large_draws_give_the_same_values_for_one_seed(monkeypatch: pytest.MonkeyPatch) -> None:
    """Acting-size draws broadcast one normal over the particles, replay-size draws gather first:
    the same uniforms and normals, so the same values (``sample``, ``sample_pre_tanh`` and
    ``sample_scored`` alike)."""
    logits, loc, scale = random_params(16, 3, 5, seed=7)
    mixture = ParticleMixture(logits, loc, scale)
    draws = []
    for threshold in (10**9, 0):  # every draw small, every draw large
        monkeypatch.setattr(mixture_module, "_GATHER_FIRST_NUMEL", threshold)
        for fn in (mixture.sample, mixture.sample_pre_tanh, mixture.sample_scored):
            th.manual_seed(11)
            with th.no_grad():
                draws.append(fn())
    for d in draws[1:]:
        th.testing.assert_close(d, draws[0], rtol=0, atol=1e-12)
    # the documented order: the particle uniforms (m, 1) per state, then one normal per dimension
    th.manual_seed(11)
    u = th.rand(16, 3, 1, dtype=th.float64)
    eps = th.randn(16, 3, 1, dtype=th.float64)
    idx = th.searchsorted(mixture.weights.cumsum(-1), u).clamp_max_(4)
    expected = (loc.expand(16, 3, 5).gather(-1, idx) + scale.expand(16, 3, 5).gather(-1, idx) * eps).squeeze(-1)
    th.testing.assert_close(draws[0], expected, rtol=0, atol=1e-12)


def test_entropy_after_a_log_prob_with_gradients_is_shared_and_exact() -> None:
    """PPO's evaluate_actions asks for log_prob, then entropy: one pass gives both, same values and gradients."""
    logits, loc, scale = random_params(12, 3, 5, seed=8)
    logits.requires_grad_()
    actions = th.randn(12, 3, dtype=th.float64)
    mixture = ParticleMixture(logits, loc, scale)
    log_prob, entropy = mixture.log_prob(actions), mixture.weight_entropy()
    assert mixture._entropy is not None
    reference = Categorical(logits=logits).entropy().sum(-1)
    th.testing.assert_close(entropy, reference)
    ours = th.autograd.grad((log_prob - 0.7 * entropy).sum(), logits)[0]
    plain = th.autograd.grad((_torch_mixture(logits, loc, scale).log_prob(actions) - 0.7 * reference).sum(), logits)[0]
    th.testing.assert_close(ours, plain)
    with th.no_grad():  # not reused outside a gradient pass
        th.testing.assert_close(mixture.weight_entropy(), reference.detach())
