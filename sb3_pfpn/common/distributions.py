"""SB3 adapter for the particle mixture (a thin layer, as contrib's maskable distributions)."""

from __future__ import annotations

from typing import TypeVar

import torch as th
from stable_baselines3.common.distributions import Distribution

from sb3_pfpn.common.mixture import ParticleMixture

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

    distribution: ParticleMixture
    #: The rule of :meth:`mode` (the policy copies its head's ``deterministic_action`` here).
    deterministic_action: str = "top"
    #: Whether :meth:`sample` also scores its draw for the :meth:`log_prob` call that follows
    #: (the policy's ``forward`` sets it; ``predict()`` only samples and leaves it off).
    score_draws: bool = False

    def __init__(self, action_dim: int, squash: bool = False) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.squash = squash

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

    def log_prob(self, actions: th.Tensor) -> th.Tensor:
        """Exact mixture log-density of raw actions ``(B, m)`` -> ``(B,)``."""
        return self.distribution.log_prob(actions)

    def entropy(self) -> th.Tensor:
        """Weight entropy summed over dimensions ``(B,)`` (the reference implementation's choice)."""
        return self.distribution.weight_entropy()

    def sample(self) -> th.Tensor:
        """A stochastic action ``(B, m)``; scored in the same pass while :attr:`score_draws` is set."""
        if self.score_draws:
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
