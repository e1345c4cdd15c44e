"""SB3 adapter for the particle mixture (a thin layer, as contrib's maskable distributions)."""

from __future__ import annotations

from typing import TypeVar

import torch as th
from stable_baselines3.common.distributions import Distribution

from sb3_pfpn.common.mixture import ParticleMixture, _version, log_softmax, scored_draw

__all__ = ["PFPNDistribution"]

SelfPFPNDistribution = TypeVar("SelfPFPNDistribution", bound="PFPNDistribution")


class PFPNDistribution(Distribution):
    """SB3 ``Distribution`` over a :class:`~sb3_pfpn.common.mixture.ParticleMixture`.

    The network part (particles and logits layer) lives in the policy's
    :class:`~sb3_pfpn.common.particle_head.ParticleHead`; this object only wraps the
    current mixture.

    :param action_dim: number of action dimensions ``m``
    :param squash: ``tanh``-squash every particle (off-policy actors)
    """

    #: The rule of :meth:`mode` (the policy copies its head's ``deterministic_action`` here).
    deterministic_action: str = "top"
    #: What :meth:`entropy` returns (the policy sets it from its ``entropy_bonus`` option).
    entropy_bonus: str = "weights"
    #: Whether :meth:`sample` also scores its draw for the :meth:`log_prob` call that follows
    #: (the policy's ``forward`` sets it; ``predict()`` only samples and leaves it off).
    score_draws: bool = False

    def __init__(self, action_dim: int, squash: bool = False) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.squash = squash
        self._mixture: ParticleMixture | None = None
        # One acting step's mixture, not built (see :meth:`acting_distribution`): the logits, the
        # log-weights and weights, the particle means and log-stds.
        self._acting: tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor, th.Tensor] | None = None
        # The last scored draw of an acting step: (the tensor, its version, its log-density).
        self._draw: tuple[th.Tensor, int | None, th.Tensor] | None = None

    @property
    def distribution(self) -> ParticleMixture:
        """The current :class:`~sb3_pfpn.common.mixture.ParticleMixture` (built on first use after an acting step)."""
        mixture = self._mixture
        if mixture is None:
            if self._acting is None:
                raise AttributeError("no mixture yet: call proba_distribution (or the policy) first")
            logits, log_weights, weights, loc, log_std = self._acting
            mixture = ParticleMixture(logits, loc, log_std.exp(), squash=self.squash, log_scale=log_std)
            mixture._log_weights, mixture._weights = log_weights, weights
            self._mixture = mixture
        return mixture

    @distribution.setter
    def distribution(self, mixture: ParticleMixture) -> None:
        self._mixture, self._acting, self._draw = mixture, None, None

    def proba_distribution_net(self, *args, **kwargs) -> None:  # type: ignore[override]
        """Not used: the policy builds a ``ParticleHead`` (it needs the action bounds)."""
        raise NotImplementedError("PFPN policies build their ParticleHead themselves.")

    def proba_distribution(
        self: SelfPFPNDistribution, logits: th.Tensor, loc: th.Tensor, log_std: th.Tensor, copy_particles: bool = True
    ) -> SelfPFPNDistribution:
        """Set the mixture.

        :param logits: ``(B, m, n)``
        :param loc: particle means ``(m, n)``
        :param log_std: particle log-stds ``(m, n)``
        :param copy_particles: copy ``loc`` and ``log_std`` (Parameters), so that a kept distribution
            (TRPO's old policy) does not follow later in-place or ``.data`` updates of the particles;
            callers that use the distribution at once (acting, a loss) may skip the copies
        :return: self
        """
        if copy_particles:  # ``exp`` already copies
            loc, log_std = loc.clone(), log_std.clone()
        self.distribution = ParticleMixture(logits, loc, log_std.exp(), squash=self.squash, log_scale=log_std)
        return self

    def acting_distribution(self, logits: th.Tensor, loc: th.Tensor, log_std: th.Tensor) -> th.Tensor:
        """Set the unsquashed mixture of one acting step (no gradient) without building the mixture object.

        SB3's ``forward`` then samples and scores: :meth:`sample` draws and scores in one pass
        (:func:`~sb3_pfpn.common.mixture.scored_draw`, the draws of ``ParticleMixture.sample``) and
        :meth:`log_prob` of the returned tensor gives that score. Anything else (``mode``,
        ``entropy``, ``distribution``) builds the mixture from these parameters first. At one
        state the Python of the mixture object and its methods costs as much as the tensor work.

        :param logits: ``(B, m, n)``
        :param loc: particle means ``(m, n)``, used as they are (no copy: the step uses them at once)
        :param log_std: particle log-stds ``(m, n)``
        :return: the weights ``(B, m, n)`` (for the acted-state statistics)
        """
        if self.squash:
            raise ValueError("acting_distribution is the unsquashed (on-policy) acting path; use proba_distribution")
        log_weights = log_softmax(logits)
        weights = log_weights.exp()
        self._mixture, self._draw = None, None
        self._acting = (logits, log_weights, weights, loc, log_std)
        return weights

    def log_prob(self, actions: th.Tensor) -> th.Tensor:
        """Exact mixture log-density of raw actions ``(B, m)`` -> ``(B,)``."""
        draw = self._draw
        if draw is not None and actions is draw[0] and _version(actions) == draw[1] and not th.is_grad_enabled():
            return draw[2]  # the acting step's draw, scored when it was drawn
        return self.distribution.log_prob(actions)

    def entropy(self) -> th.Tensor:
        """What ``ent_coef`` rewards, ``(B,)``: the weight entropy summed over dimensions (the
        reference's; ``entropy_bonus="weights"``), or ``-log pi(a)`` at one reparameterised draw
        ``a`` (``"mixture"``): an unbiased one-draw estimate of the mixture's differential entropy
        whose gradient also reaches the particles' means and stds."""
        if self.entropy_bonus == "mixture":
            return -self.distribution.rsample_and_log_prob()[1]
        return self.distribution.weight_entropy()

    def sample(self) -> th.Tensor:
        """A stochastic action ``(B, m)``; scored in the same pass while :attr:`score_draws` is set."""
        if self.score_draws:
            acting = self._acting
            if acting is not None and not th.is_grad_enabled():
                _, log_weights, weights, loc, log_std = acting
                x, log_prob = scored_draw(log_weights, weights, loc, log_std.exp(), log_std)
                self._draw = (x, _version(x), log_prob)
                return x
            return self.distribution.sample_scored()
        return self.distribution.sample()

    def mode(self) -> th.Tensor:
        """The deterministic action ``(B, m)``: by default the highest-weight particle's mean
        (``deterministic_action="top"``), else the weight-averaged particle action (``"mean"``)."""
        return self.distribution.deterministic(self.deterministic_action)

    def actions_from_params(
        self, logits: th.Tensor, loc: th.Tensor, log_std: th.Tensor, deterministic: bool = False
    ) -> th.Tensor:
        """Actions ``(B, m)`` from the mixture parameters."""
        self.proba_distribution(logits, loc, log_std)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, logits: th.Tensor, loc: th.Tensor, log_std: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Sampled actions ``(B, m)`` and their log-densities ``(B,)``."""
        actions = self.actions_from_params(logits, loc, log_std)
        return actions, self.log_prob(actions)
