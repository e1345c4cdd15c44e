"""The deterministic actor of a trained policy as a small, pure ``nn.Module`` (no SB3 at call time).

:func:`deterministic_actor` rebuilds what ``model.predict(obs, deterministic=True)`` computes
from the policy's own parts, and nothing else:

    obs ``(B, *obs_shape)`` -> [VecNormalize: ``clip((obs - mean) / sqrt(var + eps), -c, c)``]
    -> SB3 preprocessing (``float``, ``/ 255`` for images) -> features extractor -> actor MLP
    -> action head -> [``tanh``] -> unscale to the Box (squashed actors) or clip to it
    -> ``(B, *action_shape)``.

The action heads:

- PFPN (:class:`~sb3_pfpn.common.particle_head.ParticleHead`): the logits layer and the
  particles, then the head's own ``deterministic_action`` rule computed by the mixture's
  :meth:`~sb3_pfpn.common.mixture.ParticleMixture.deterministic` -- the very function
  ``predict`` calls, so every rule exports (``"top"``: ``argmax`` and a gather; ``"mean"``: the
  weight-averaged particle action; ``"density"``: the particle mean of highest mixture density).
  The weight statistics, the resampling and the sampling code are left out, so the module has no
  data-dependent branch and traces to a fixed graph.
- SB3's Gaussian: the mean layer (``action_net`` on-policy, ``mu`` for SAC/TQC); TD3/DDPG's
  deterministic ``mu`` network; DPG's actor network.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

from sb3_pfpn.common.mixture import ParticleMixture
from sb3_pfpn.common.particle_head import DETERMINISTIC_ACTIONS, ParticleHead
from sb3_pfpn.common.particle_layout import shape_logits

__all__ = ["DeterministicActor", "ObsNormalizer", "ParticleArgmax", "ParticleDeterministic", "deterministic_actor"]


class ObsNormalizer(nn.Module):
    """``VecNormalize``'s observation normalisation with frozen statistics.

    :param mean: running mean, ``obs_shape``
    :param var: running variance, ``obs_shape``
    :param epsilon: VecNormalize's ``epsilon``
    :param clip_obs: VecNormalize's ``clip_obs``
    """

    mean: th.Tensor
    std: th.Tensor

    def __init__(self, mean: np.ndarray, var: np.ndarray, epsilon: float, clip_obs: float) -> None:
        super().__init__()
        # VecNormalize computes in float64 (its statistics' dtype) and the policy casts the result
        # to float32: the same float64 operations here give the same float32 observations, bit for bit.
        self.register_buffer("mean", th.as_tensor(np.asarray(mean, dtype=np.float64)))
        self.register_buffer("std", th.as_tensor(np.sqrt(np.asarray(var, dtype=np.float64) + epsilon)))
        self.clip_obs = float(clip_obs)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """``(B, *obs_shape)`` float32 -> normalised, same shape, float32."""
        return th.clamp((obs.double() - self.mean) / self.std, -self.clip_obs, self.clip_obs).float()


class ParticleDeterministic(nn.Module):
    """A particle head's deterministic action under its own rule (``head.deterministic_action``).

    The action is :meth:`ParticleMixture.deterministic(rule) <sb3_pfpn.common.mixture.ParticleMixture.deterministic>`
    of the mixture built from the copied logits layer and particles: the function ``predict``
    calls, not a second formula.

    :param head: the trained head (its logits layer, particle means and log-stds are copied)
    :param squash: apply ``tanh`` (off-policy actors, whose particles live in pre-tanh space)
    :raises NotImplementedError: for a rule the exporter does not know (never exported wrong)
    """

    loc: th.Tensor
    log_std: th.Tensor

    def __init__(self, head: ParticleHead, squash: bool) -> None:
        super().__init__()
        rule = head.deterministic_action
        if rule not in DETERMINISTIC_ACTIONS:
            raise NotImplementedError(
                f"cannot export deterministic_action={rule!r}: the exporter knows {DETERMINISTIC_ACTIONS}"
            )
        self.action_dim, self.n_particles, self.squash, self.rule = head.action_dim, head.n_particles, squash, rule
        self.logits_bound, self.ordinal = head.logits_bound, head.ordinal
        self.logits_net = copy.deepcopy(head.logits_net)
        self.register_buffer("loc", head.loc.detach().clone())
        self.register_buffer("log_std", head.log_std.detach().clone())

    def forward(self, latent: th.Tensor) -> th.Tensor:
        """Actor latent ``(B, latent_dim)`` -> actions ``(B, m)`` (in ``[-1, 1]`` when squashed)."""
        logits = self.logits_net(latent).view(-1, self.action_dim, self.n_particles)  # (B, m, n)
        if self.logits_bound is not None or self.ordinal:  # the head's logits rules, the same function
            logits = shape_logits(logits, self.logits_bound, self.ordinal)
        mixture = ParticleMixture(logits, self.loc, self.log_std.exp(), squash=self.squash, log_scale=self.log_std)
        return mixture.deterministic(self.rule)

    def extra_repr(self) -> str:
        return f"m={self.action_dim}, n={self.n_particles}, squash={self.squash}, rule={self.rule!r}"


#: The name this head had while it exported the ``"top"`` rule only (kept importable).
ParticleArgmax = ParticleDeterministic


class DeterministicActor(nn.Module):
    """``obs (B, *obs_shape) -> action (B, *action_shape)``, as ``predict(obs, deterministic=True)``.

    :param features: preprocessing and features extractor, ``(B, *obs_shape) -> (B, features_dim)``
    :param latent: the actor MLP, ``(B, features_dim) -> (B, latent_dim)``
    :param head: the action head, ``(B, latent_dim) -> (B, m)``
    :param action_space: the policy's Box action space
    :param squashed: the head's output is in ``[-1, 1]`` and is unscaled to the Box (SB3's
        ``squash_output``); otherwise it is clipped to the Box
    :param clip_actions: clip (unsquashed actors) as ``predict`` does; ``False`` returns the raw
        head output (squashed actors are unscaled in both cases)
    :param normalizer: a frozen ``VecNormalize`` observation normalisation, applied first
    :param image: the observations are images divided by 255 (SB3's ``normalize_images``)
    """

    low: th.Tensor
    high: th.Tensor

    def __init__(
        self,
        features: nn.Module,
        latent: nn.Module,
        head: nn.Module,
        action_space: spaces.Box,
        squashed: bool,
        clip_actions: bool = True,
        normalizer: ObsNormalizer | None = None,
        image: bool = False,
    ) -> None:
        super().__init__()
        self.normalizer = normalizer if normalizer is not None else nn.Identity()
        self.features, self.latent, self.head = features, latent, head
        self.register_buffer("low", th.as_tensor(action_space.low.reshape(-1), dtype=th.float32))
        self.register_buffer("high", th.as_tensor(action_space.high.reshape(-1), dtype=th.float32))
        self.action_shape = tuple(int(d) for d in action_space.shape)
        self.squashed, self.clip_actions, self.image = squashed, clip_actions, image

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """Observations ``(B, *obs_shape)`` -> actions ``(B, *action_shape)``."""
        x = self.normalizer(obs.float())
        if self.image:
            x = x / 255.0
        action = self.head(self.latent(self.features(x)))  # (B, m)
        if self.squashed:  # SB3's unscale_action
            action = self.low + 0.5 * (action + 1.0) * (self.high - self.low)
        elif self.clip_actions:
            action = th.maximum(th.minimum(action, self.high), self.low)
        return action.reshape((-1, *self.action_shape))


def _policy_of(model: BaseAlgorithm | BasePolicy) -> BasePolicy:
    policy = model.policy if isinstance(model, BaseAlgorithm) else model
    if not isinstance(policy, BasePolicy):
        raise TypeError(f"Expected an SB3 algorithm or policy, got {type(model).__name__}")
    return policy


def _parts(policy: BasePolicy) -> tuple[nn.Module, nn.Module, nn.Module]:
    """Features extractor, actor MLP and action head of the policy's deterministic path (copies)."""
    from sb3_pfpn.dpg.policies import DPGPolicy

    if isinstance(policy, DPGPolicy):  # DPG's actor: preprocessing + extractor + MLP in one module
        dpg_actor = policy.actor
        return copy.deepcopy(dpg_actor.features_extractor), nn.Identity(), copy.deepcopy(dpg_actor.head)
    if isinstance(policy, ActorCriticPolicy):  # PPO, A2C, TRPO (PFPN, DISCRETE is refused below, Gaussian)
        pi_extractor = policy.features_extractor if policy.share_features_extractor else policy.pi_features_extractor
        net = policy.action_net
        if isinstance(net, ParticleHead):
            head: nn.Module = ParticleDeterministic(net, squash=False)
        elif isinstance(net, nn.Linear) and type(policy.action_dist).__name__ == "DiagGaussianDistribution":
            head = copy.deepcopy(net)  # the Gaussian's mode is its mean
        else:
            raise NotImplementedError(
                f"Exporting {type(policy).__name__} with a {type(policy.action_dist).__name__} is not supported: "
                "sb3_pfpn.export handles PFPN and diagonal-Gaussian actors on Box action spaces."
            )
        return copy.deepcopy(pi_extractor), copy.deepcopy(policy.mlp_extractor.policy_net), head
    actor: Any = getattr(policy, "actor", None)  # SB3's SAC/TD3 Actor or a PFPN actor (duck-typed below)
    if actor is None or not hasattr(actor, "features_extractor"):
        raise NotImplementedError(f"Exporting {type(policy).__name__} is not supported (no actor found).")
    extractor: nn.Module = copy.deepcopy(actor.features_extractor)
    if isinstance(getattr(actor, "head", None), ParticleHead):  # PFPN SAC/TQC/CrossQ and TD3/DDPG actors
        return extractor, copy.deepcopy(actor.latent_pi), ParticleDeterministic(actor.head, squash=True)
    if hasattr(actor, "latent_pi") and isinstance(getattr(actor, "mu", None), nn.Linear):  # SB3 SAC/TQC Gaussian
        if getattr(actor, "use_sde", False):
            raise NotImplementedError("Exporting a gSDE actor (use_sde=True) is not supported.")
        return extractor, copy.deepcopy(actor.latent_pi), nn.Sequential(copy.deepcopy(actor.mu), nn.Tanh())
    if isinstance(getattr(actor, "mu", None), nn.Sequential):  # SB3 TD3/DDPG: mu ends in tanh
        return extractor, nn.Identity(), copy.deepcopy(actor.mu)
    raise NotImplementedError(f"Exporting the actor of {type(policy).__name__} ({type(actor).__name__}) is not supported.")


def deterministic_actor(
    model: BaseAlgorithm | BasePolicy,
    vec_normalize: VecNormalize | None = None,
    clip_actions: bool = True,
) -> DeterministicActor:
    """The deterministic actor of a PFPN or SB3 policy as a pure module (a copy, in eval mode, on the CPU).

    Supported: PPO, A2C, TRPO (``ActorCriticPolicy``: PFPN and Gaussian), SAC, TQC, CrossQ, TD3,
    DDPG (PFPN and SB3's own actors) and :class:`~sb3_pfpn.dpg.dpg.DPG`, with Box (vector or image)
    observations and Box actions.

    :param model: the algorithm or its policy
    :param vec_normalize: fold this ``VecNormalize``'s observation statistics in (frozen), so the
        module takes raw observations; reward statistics are irrelevant here
    :param clip_actions: clip unsquashed actions to the Box as ``predict`` does
    :return: the module, ``obs (B, *obs_shape) -> action (B, *action_shape)``
    """
    policy = _policy_of(model)
    obs_space, action_space = policy.observation_space, policy.action_space
    if not isinstance(action_space, spaces.Box):
        raise NotImplementedError(f"Only Box action spaces can be exported, got {action_space}")
    if not isinstance(obs_space, spaces.Box):
        raise NotImplementedError(
            f"Only Box observation spaces can be exported (one input tensor), got {type(obs_space).__name__}; "
            "flatten Dict observations with gymnasium's FlattenObservation wrapper before training."
        )
    features, latent, head = _parts(policy)
    normalizer = None
    if vec_normalize is not None and vec_normalize.norm_obs:
        rms: Any = vec_normalize.obs_rms
        normalizer = ObsNormalizer(rms.mean, rms.var, vec_normalize.epsilon, vec_normalize.clip_obs)
    module = DeterministicActor(
        features,
        latent,
        head,
        action_space,
        squashed=bool(policy.squash_output),
        clip_actions=clip_actions,
        normalizer=normalizer,
        image=bool(policy.normalize_images and is_image_space(obs_space)),
    )
    return module.to("cpu").eval().requires_grad_(False)
