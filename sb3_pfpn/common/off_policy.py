"""The PFPN parts of off-policy actors and policies (SAC, TQC, CrossQ; TD3, DDPG).

Off-policy replay buffers hold actions scaled to ``[-1, 1]``, so these actors squash every
particle with ``tanh`` (particles start evenly spaced in tanh space). Two actor flavours:

- :class:`PFPNSquashedActorMixin` (SAC family): stochastic; ``action_log_prob`` draws with
  the Gumbel-softmax straight-through reparameterisation and scores the draw with the exact
  mixture density.
- :class:`PFPNDeterministicActorMixin` (TD3/DDPG): ``tanh(mu[argmax w])`` with the
  straight-through gradient through ``softmax(logits)``; exploration comes from SB3's
  action noise and the particle stds are fixed (they only scale the resampling jitter).

:class:`PFPNOffPolicyMixin` is the policy part: kwargs, ``make_actor``, the weight
statistics of acted states, and resampling at the first acting step after a gradient phase.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_pfpn.common import fused
from sb3_pfpn.common.checks import check_box_space
from sb3_pfpn.common.distributions import PFPNDistribution
from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.options import GAUSSIAN_ONLY_KWARGS, ParticleOptions, split_policy_kwargs
from sb3_pfpn.common.particle_head import ParticleHead, called_from_collection, squashed_particles

__all__ = ["PFPNDeterministicActorMixin", "PFPNOffPolicyMixin", "PFPNSquashedActorMixin"]


class _ParticleActorMixin:
    """Shared by both actor flavours: the head after the latent MLP, and the mixture."""

    head: ParticleHead
    particle_options: ParticleOptions
    latent_pi: nn.Module

    def _add_head(self, particle_options: ParticleOptions) -> None:
        action_space = self.action_space  # type: ignore[attr-defined]
        check_box_space(action_space)
        m = get_action_dim(action_space)
        net_arch = self.net_arch  # type: ignore[attr-defined]
        last_layer_dim = net_arch[-1] if len(net_arch) > 0 else self.features_dim  # type: ignore[attr-defined]
        loc, std = squashed_particles(m, particle_options.n_particles)
        self.particle_options = particle_options
        self.head = particle_options.make_head(last_layer_dim, loc, std, squashed=True)
        self.action_dist = PFPNDistribution(m, squash=True)

    def get_mixture(self, obs: PyTorchObs) -> ParticleMixture:
        """The squashed particle mixture for a batch of observations (``(B, m)`` events)."""
        features = self.extract_features(obs, self.features_extractor)  # type: ignore[attr-defined]
        logits = self.head(self.latent_pi(features))
        # used at once (acting or a loss): no copies of the particles needed
        mixture = self.action_dist.proba_distribution(
            logits, self.head.loc, self.head.log_std, copy_particles=False
        ).distribution
        self.head.observe(mixture)
        return mixture

    def set_training_mode(self, mode: bool) -> None:
        """SB3's switch; entering a gradient phase arms the next acting-time resampling."""
        if mode:
            self.head.mark_gradient_phase()
        super().set_training_mode(mode)  # type: ignore[misc]

    def get_std(self) -> th.Tensor:
        """gSDE only; PFPN actors have particle stds instead (``head.std``)."""
        raise ValueError("get_std() is a gSDE feature; PFPN actors have no gSDE. Use actor.head.std for the particle stds.")

    def reset_noise(self, batch_size: int = 1) -> None:
        """gSDE only: PFPN policies do not support ``use_sde=True``."""
        raise ValueError("reset_noise() is a gSDE feature; PFPN policies do not support use_sde=True.")


class PFPNSquashedActorMixin(_ParticleActorMixin):
    """Stochastic PFPN actor for the SAC family; put it before the SB3 ``Actor`` in the bases.

    The parent actor is built as usual (its latent MLP, batch-renorm layers and all); its
    Gaussian ``mu``/``log_std`` layers are then replaced by a :class:`~sb3_pfpn.common.particle_head.ParticleHead`.

    :param args: the SB3 actor's arguments
    :param particle_options: the PFPN knobs
    :param temperature: Gumbel-softmax temperature of ``action_log_prob`` (reference: 1.0)
    :param kwargs: the SB3 actor's keyword arguments (``use_sde`` must be False)
    """

    def __init__(self, *args: Any, particle_options: ParticleOptions, temperature: float = 1.0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        del self.mu, self.log_std  # type: ignore[attr-defined]  # the Gaussian layers
        self._add_head(particle_options)
        self.temperature = temperature

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        data.update(particle_options=self.particle_options, temperature=self.temperature)
        return data

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        """Actions in ``[-1, 1]``, ``(B, m)``: a draw, or the deterministic action (``deterministic_action``)."""
        mixture = self.get_mixture(obs)
        return mixture.deterministic(self.head.deterministic_action) if deterministic else mixture.sample()

    def action_log_prob(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """Reparameterised actions ``(B, m)`` and their exact log-densities ``(B,)``."""
        features = self.extract_features(obs, self.features_extractor)  # type: ignore[attr-defined]
        head = self.head
        # SAC's two calls per update (the actor loss, the critic target): one fused pass each on
        # particle-major logits; the same values and gradients as get_mixture(obs).rsample_and_log_prob
        lt = head.particle_major_logits(self.latent_pi(features))
        if not th.is_grad_enabled():
            return fused.squashed_sample_log_prob_nograd_pm(lt, head.loc, head.log_std)
        if lt.requires_grad:
            return fused.squashed_sample_log_prob_pm(lt, head.loc, head.log_std, self.temperature)
        return self.get_mixture(obs).rsample_and_log_prob(temperature=self.temperature)  # frozen logits layer


class PFPNDeterministicActorMixin(_ParticleActorMixin):
    """Deterministic PFPN actor for TD3/DDPG; put it before SB3's TD3 ``Actor`` in the bases.

    :param args: the SB3 actor's arguments
    :param particle_options: the PFPN knobs (``learn_std`` is False: stds get no gradient here)
    :param kwargs: the SB3 actor's keyword arguments
    """

    def __init__(self, *args: Any, particle_options: ParticleOptions, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        del self.mu  # type: ignore[attr-defined]  # the deterministic MLP ending in tanh
        self.latent_pi = nn.Sequential(*create_mlp(self.features_dim, -1, self.net_arch, self.activation_fn))  # type: ignore[attr-defined]
        self._add_head(particle_options)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        data.update(particle_options=self.particle_options)
        return data

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """``tanh(mu[argmax w])`` in ``[-1, 1]``, ``(B, m)``, with the straight-through gradient.

        The values and gradients of ``get_mixture(obs).deterministic_st()``, from the logits
        directly: no distribution object on the three per-step calls (acting, the target actor,
        the actor loss), whose Python work costs more inside ``train()`` than alone.
        """
        features = self.extract_features(obs, self.features_extractor)  # type: ignore[attr-defined]
        head = self.head
        logits = head(self.latent_pi(features))
        head.observe_logits(logits)  # acting: the weights feed the statistics (a no-op otherwise)
        if th.is_grad_enabled() and (logits.requires_grad or head.loc.requires_grad):
            return fused.straight_through_mode(logits, head.loc, squash=True)
        return fused.squashed_mode(logits, head.loc)


class PFPNOffPolicyMixin:
    """The PFPN part of an off-policy policy; put it before the SB3 policy in the bases.

    :param observation_space: observation space
    :param action_space: action space, a finite 1-D ``spaces.Box``
    :param lr_schedule: learning-rate schedule
    :param kwargs: the PFPN knobs of :class:`~sb3_pfpn.common.options.ParticleOptions`,
        ``temperature`` (stochastic actors) and the SB3 policy's own arguments
        (``net_arch``, ``activation_fn``, ``n_critics``, ...); ``use_sde`` must be False
    """

    #: The SB3 policy class this mixin extends (its constructor arguments are accepted).
    sb3_policy: ClassVar[type[BasePolicy]]
    #: The PFPN actor class ``make_actor`` builds.
    actor_class: ClassVar[type[BasePolicy]]
    #: Whether the actor is deterministic (TD3/DDPG): no temperature, fixed stds.
    deterministic_actor: ClassVar[bool] = False
    #: Features extractor used when the caller gives none (``NatureCNN`` for the Cnn variants, ...).
    default_features_extractor: ClassVar[type | None] = None
    actor: Any
    particle_options: ParticleOptions

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Schedule, **kwargs: Any
    ) -> None:
        if self.default_features_extractor is not None:
            kwargs.setdefault("features_extractor_class", self.default_features_extractor)
        extra: tuple[str, ...] = () if self.deterministic_actor else ("temperature",)
        temperature = kwargs.pop("temperature", 1.0) if not self.deterministic_actor else None
        if self.deterministic_actor:
            if kwargs.get("learn_std", False):
                raise ValueError(
                    "learn_std=True has no effect for the deterministic TD3/DDPG PFPN actor: its action is "
                    "tanh(mu[argmax w]) and the particle stds only scale the resampling jitter. Drop learn_std."
                )
            kwargs["learn_std"] = False
            if kwargs.get("deterministic_action", "top") != "top":
                raise ValueError(
                    "deterministic_action must be 'top' for the TD3/DDPG PFPN actor: the action it trains and acts "
                    "with is tanh(mu[argmax w]); 'mean' is for stochastic policies (PPO/A2C/SAC/...). Drop it."
                )
        options, kwargs = split_policy_kwargs(kwargs, self.sb3_policy, type(self).__name__, extra=extra)
        check_box_space(action_space)
        if temperature is not None and not temperature > 0:
            raise ValueError(f"temperature must be > 0 (the reference uses 1.0), got {temperature!r}")
        self.particle_options = options
        self.temperature = temperature
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)  # type: ignore[call-arg]

    @property
    def n_particles(self) -> int:
        """Particles per action dimension."""
        return self.particle_options.n_particles

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> BasePolicy:
        """The PFPN actor (SB3's ``make_actor`` hook)."""
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)  # type: ignore[attr-defined]
        extra: dict[str, Any] = {"particle_options": self.particle_options}
        if not self.deterministic_actor:
            extra["temperature"] = self.temperature
        return self.actor_class(**actor_kwargs, **extra).to(self.device)  # type: ignore[attr-defined]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        for key in GAUSSIAN_ONLY_KWARGS:
            data.pop(key, None)
        data.update(self.particle_options.to_kwargs())
        if self.deterministic_actor:
            data.pop("learn_std")
        else:
            data["temperature"] = self.temperature
        return data

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        """SB3's ``_predict``; called by an algorithm's ``collect_rollouts`` it is an acting step.

        Acting steps feed the weight statistics; the first one after a gradient phase runs a
        due resampling first (and mirrors it into ``actor_target`` when there is one).
        Every other call (``predict()`` or ``evaluate_policy`` outside ``learn()``, deterministic
        or not) changes nothing.
        """
        if self.training or not called_from_collection(self):  # type: ignore[attr-defined]
            return super()._predict(observation, deterministic)  # type: ignore[misc]
        plan = self.actor.head.maybe_resample(self.actor.optimizer)
        if plan is not None:
            self._mirror_into_target(plan)
        with self.actor.head.tracking():
            return super()._predict(observation, deterministic)  # type: ignore[misc]

    def _mirror_into_target(self, plan: Any) -> None:
        target = getattr(self, "actor_target", None)
        if target is not None:
            target.head.copy_rewritten(self.actor.head, plan)

    def resample_particles(self) -> int:
        """Resample dead particles now (manual use, between gradient phases).

        :return: number of particles rewritten
        """
        plan = self.actor.head.resample_particles(self.actor.optimizer)
        self._mirror_into_target(plan)
        return plan.count

    def get_particles(self) -> tuple[th.Tensor, th.Tensor]:
        """Pre-tanh particle means and stds, each ``(m, n)`` (detached copies)."""
        return self.actor.head.loc.detach().clone(), self.actor.head.std.detach().clone()
