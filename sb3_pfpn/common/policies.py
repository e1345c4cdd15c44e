"""PFPN actor-critic policies for the on-policy algorithms (PPO, A2C, TRPO; RecurrentPPO in ``sb3_pfpn.ppo_recurrent``).

They extend SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` through its
hooks only: ``_build`` puts a :class:`ParticleHead` where the Gaussian ``action_net`` would
be, ``_get_action_dist_from_latent`` returns the particle mixture. ``forward`` (SB3 calls it
only while collecting) feeds the weight statistics and triggers the resampling at the first
acting step after a gradient phase.
"""

from __future__ import annotations

from functools import partial
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_pfpn.common.checks import check_box_space
from sb3_pfpn.common.distributions import PFPNDistribution
from sb3_pfpn.common.options import GAUSSIAN_ONLY_KWARGS, ON_POLICY_LOGITS_GAIN, ParticleOptions, split_policy_kwargs
from sb3_pfpn.common.particle_head import ParticleHead, called_from_collection, even_particles

__all__ = [
    "PFPNActorCriticCnnPolicy",
    "PFPNActorCriticPolicy",
    "PFPNMultiInputActorCriticPolicy",
    "PFPNOnPolicyMixin",
]


class PFPNOnPolicyMixin:
    """The PFPN part of an on-policy actor-critic policy; put it before the SB3 class in the bases.

    Xu & Karamouzas, "Adaptive Discretization for Continuous Control using Particle
    Filtering Policy Network" (arXiv 2003.06959); reference implementation:
    https://github.com/xupei0610/PFPN. Each action dimension is a mixture of
    ``n_particles`` state-independent Gaussians with state-dependent weights.

    :param observation_space: observation space
    :param action_space: action space, a finite 1-D ``spaces.Box``
    :param lr_schedule: learning-rate schedule
    :param action_range: ``(low, high)`` to place the particles on instead of the Box
        bounds (required when those are infinite)
    :param kwargs: the PFPN knobs of :class:`~sb3_pfpn.common.options.ParticleOptions`
        (``n_particles``, ``resample_interval``, ...) and the SB3 policy's own arguments
        (``net_arch``, ``activation_fn``, ``ortho_init``, ``features_extractor_class``, ...);
        ``use_sde`` must be False
    """

    #: The SB3 policy class this mixin extends (its constructor arguments are accepted).
    sb3_policy: ClassVar[type[ActorCriticPolicy]] = ActorCriticPolicy
    #: Features extractor used when the caller gives none (``NatureCNN`` for the Cnn variants, ...).
    default_features_extractor: ClassVar[type | None] = None
    action_net: ParticleHead
    action_dist: PFPNDistribution
    particle_options: ParticleOptions

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        action_range: tuple[Any, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if self.default_features_extractor is not None:
            kwargs.setdefault("features_extractor_class", self.default_features_extractor)
        options, kwargs = split_policy_kwargs(kwargs, self.sb3_policy, type(self).__name__, extra=("action_range",))
        low, high = check_box_space(action_space, action_range)
        # Plain attributes may be set before nn.Module.__init__; _build (called by the
        # parent constructor) needs them.
        self.particle_options = options
        self.action_range = action_range
        self._particle_low, self._particle_high = low, high
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)  # type: ignore[call-arg]

    @property
    def n_particles(self) -> int:
        """Particles per action dimension."""
        return self.particle_options.n_particles

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        for key in GAUSSIAN_ONLY_KWARGS:
            data.pop(key, None)
        data.update(self.particle_options.to_kwargs(), action_range=self.action_range)
        return data

    def make_particle_head(self, latent_dim: int) -> ParticleHead:
        """Build the particle head, particles evenly spaced over the action range.

        :param latent_dim: size of the actor latent
        :return: the head
        """
        loc, std = even_particles(self._particle_low, self._particle_high, self.n_particles)
        return self.particle_options.make_head(latent_dim, loc, std)

    def _build(self, lr_schedule: Schedule) -> None:
        """Create the networks and the optimizer (SB3's ``_build`` with a particle head)."""
        self._build_mlp_extractor()  # type: ignore[attr-defined]
        self.action_dist = PFPNDistribution(int(np.prod(self.action_space.shape)))  # type: ignore[attr-defined]
        self.action_dist.entropy_bonus = self.particle_options.entropy_bonus
        self.action_net = self.make_particle_head(self.mlp_extractor.latent_dim_pi)  # type: ignore[attr-defined]
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)  # type: ignore[attr-defined]
        if self.ortho_init:  # type: ignore[attr-defined]
            # SB3's gains; the logits layer gets the reference's 1.0 (its output layer has no
            # activation) unless logits_gain is set (0.01: SB3's action-head gain, near-uniform weights).
            gain = self.particle_options.logits_gain
            module_gains: dict[nn.Module, float] = {
                self.features_extractor: np.sqrt(2),  # type: ignore[attr-defined]
                self.mlp_extractor: np.sqrt(2),  # type: ignore[attr-defined]
                self.action_net: ON_POLICY_LOGITS_GAIN if gain is None else gain,
                self.value_net: 1,
            }
            if not self.share_features_extractor:  # type: ignore[attr-defined]
                del module_gains[self.features_extractor]  # type: ignore[attr-defined]
                module_gains[self.pi_features_extractor] = np.sqrt(2)  # type: ignore[attr-defined]
                module_gains[self.vf_features_extractor] = np.sqrt(2)  # type: ignore[attr-defined]
            for module, gain in module_gains.items():
                module.apply(partial(self.init_weights, gain=gain))  # type: ignore[attr-defined]
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[attr-defined]

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> PFPNDistribution:
        """The particle mixture for the actor latent ``(B, latent_dim_pi)``."""
        head, dist = self.action_net, self.action_dist
        logits = head(latent_pi)
        dist.deterministic_action = head.deterministic_action
        grad = th.is_grad_enabled()
        if head._flags["tracking"] and not grad:
            # an acting step of collect_rollouts: no mixture object, SB3's forward samples and scores next
            head.observe_weights(dist.acting_distribution(logits, head.loc, head.log_std))
            return dist
        # Only a distribution built without gradient in a gradient phase is kept for later (TRPO's old policy).
        keep = self.training and not grad  # type: ignore[attr-defined]
        dist.proba_distribution(logits, head.loc, head.log_std, copy_particles=keep)
        head.observe(dist.distribution)
        return dist

    def forward(self, *args: Any, **kwargs: Any) -> Any:
        """SB3's forward; called by an algorithm's ``collect_rollouts`` it also feeds the weight statistics.

        At the first acting step after a gradient phase a due resampling runs first, so a
        rollout is always collected and scored by one and the same mixture. Calls from
        anywhere else (a user's ``policy(obs)``, ``predict()``, ``evaluate_policy``) change nothing.
        """
        dist = self.action_dist
        dist.score_draws = True  # SB3's forward scores what it samples: one pass does both
        try:
            if self.training or not called_from_collection(self):  # type: ignore[attr-defined]
                return super().forward(*args, **kwargs)  # type: ignore[misc]
            return self._collection_forward(*args, **kwargs)
        finally:
            dist.score_draws = False

    def _collection_forward(self, *args: Any, **kwargs: Any) -> Any:
        head = self.action_net
        head.maybe_resample(self.optimizer)
        flags = head._flags  # what head.tracking() sets, without a context manager on the per-step path
        flags["tracking"] = True
        try:
            if th.is_grad_enabled():
                return super().forward(*args, **kwargs)  # type: ignore[misc]
            # SB3 collects under no_grad; inference mode also skips the autograd bookkeeping of
            # every tensor operation (~10% of the acting pass at one state). The actions, values
            # and log-probs it returns go into the rollout buffer as NumPy arrays.
            with th.inference_mode():
                return super().forward(*args, **kwargs)  # type: ignore[misc]
        finally:
            flags["tracking"] = False

    def set_training_mode(self, mode: bool) -> None:
        """SB3's switch; entering a gradient phase arms the next collection-time resampling."""
        if mode:
            self.action_net.mark_gradient_phase()
        super().set_training_mode(mode)  # type: ignore[misc]

    def resample_particles(self) -> int:
        """Resample dead particles now (manual use, between gradient phases).

        :return: number of particles rewritten
        """
        return self.action_net.resample_particles(self.optimizer).count

    def get_particles(self) -> tuple[th.Tensor, th.Tensor]:
        """Particle means and stds, each ``(m, n)`` (detached copies)."""
        return self.action_net.loc.detach().clone(), self.action_net.std.detach().clone()


class PFPNActorCriticPolicy(PFPNOnPolicyMixin, ActorCriticPolicy):  # type: ignore[misc]  # narrower action_net/action_dist
    """Actor-critic policy (PPO, A2C, TRPO) whose actor is a Particle Filtering Policy Network.

    See :class:`PFPNOnPolicyMixin` for the arguments.
    """


class PFPNActorCriticCnnPolicy(PFPNActorCriticPolicy):
    """:class:`PFPNActorCriticPolicy` with SB3's ``NatureCNN`` features extractor by default (images)."""

    default_features_extractor = NatureCNN


class PFPNMultiInputActorCriticPolicy(PFPNActorCriticPolicy):
    """:class:`PFPNActorCriticPolicy` with SB3's ``CombinedExtractor`` by default (dict observations)."""

    default_features_extractor = CombinedExtractor
