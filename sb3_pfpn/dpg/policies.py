"""Policies of the DPG algorithm: a deterministic actor, compatible advantage weights, a baseline.

``MlpPolicy``: neural actor ``mu_theta(s)`` (MLP on the features), by default bounded to the
action Box by a scaled tanh, and an MLP baseline V^v.
``LinearPolicy``: a linear actor and baseline ``V^v(s) = v^T phi(s) + b`` on fixed features
(e.g. :class:`~sb3_pfpn.common.features.TileCoding`), as in the paper, with the defaults that
learn: features chosen from the observation space, the output squashed into the Box
(``low + (tanh(theta^T phi) + 1) / 2 (high - low)``, a deviation that keeps ``mu(s)`` where the
stored, capped actions are) and no actor bias. ``bounded_actor=False, actor_bias=True`` is the
paper's unbounded linear actor.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim, preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_pfpn.common.features import auto_features, resolve_features_extractor

__all__ = ["BoxSquash", "DPGPolicy", "LinearPolicy", "MlpPolicy", "auto_value_net_arch"]


class BoxSquash(nn.Module):
    """``low + (tanh(x) + 1) / 2 * (high - low)``: maps ``(B, m)`` pre-activations into the Box ``[low, high]``.

    :param low: lower bounds ``(m,)``
    :param high: upper bounds ``(m,)``
    """

    low: th.Tensor
    half_range: th.Tensor

    def __init__(self, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__()
        # not persistent: models saved before this module existed load unchanged
        self.register_buffer("low", th.as_tensor(low, dtype=th.float32), persistent=False)
        self.register_buffer("half_range", th.as_tensor((high - low) / 2, dtype=th.float32), persistent=False)

    def forward(self, x: th.Tensor) -> th.Tensor:
        """Actions ``(B, m)`` inside the Box."""
        return self.low + (th.tanh(x) + 1.0) * self.half_range


class _FeatureNet(nn.Module):
    """Preprocessing, features extractor and MLP as one module (so ``torch.func`` can call it)."""

    features_extractor: BaseFeaturesExtractor
    head: nn.Sequential

    def __init__(
        self, observation_space: spaces.Space, extractor: BaseFeaturesExtractor, head: nn.Sequential, normalize_images: bool
    ) -> None:
        super().__init__()
        self.observation_space, self.normalize_images = observation_space, normalize_images
        self.features_extractor, self.head = extractor, head

    def features(self, obs: PyTorchObs) -> th.Tensor:
        """The features extractor's output ``(B, d)``."""
        return self.features_extractor(preprocess_obs(obs, self.observation_space, normalize_images=self.normalize_images))

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        return self.head(self.features(obs))

    @property
    def has_fixed_features(self) -> bool:
        """The features extractor has no parameters (tile coding, RBF, flatten), cached."""
        if "_fixed" not in self.__dict__:
            self.__dict__["_fixed"] = not any(True for _ in self.features_extractor.parameters())
        return self.__dict__["_fixed"]

    @property
    def is_linear(self) -> bool:
        """A single ``nn.Linear`` on parameter-free features: the Jacobian has a closed form."""
        return self.has_fixed_features and len(self.head) == 1 and isinstance(self.head[0], nn.Linear)

    @property
    def is_bounded_linear(self) -> bool:
        """An ``nn.Linear`` then :class:`BoxSquash` on parameter-free features (closed-form Jacobian too)."""
        return (
            self.has_fixed_features
            and len(self.head) == 2
            and isinstance(self.head[0], nn.Linear)
            and isinstance(self.head[1], BoxSquash)
        )


class DPGPolicy(BasePolicy):
    """Deterministic actor, compatible critic weights ``w`` (and ``u`` for COPDAC-GQ), baseline V^v.

    ``w`` and ``u`` have one entry per actor parameter (``n``); they are buffers, saved with the policy.

    :param observation_space: observation space
    :param action_space: a 1-D ``spaces.Box``
    :param lr_schedule: unused (step sizes live in the algorithm); kept for SB3's constructor protocol
    :param net_arch: hidden layers of the actor (``[]``: linear in the features)
    :param value_net_arch: hidden layers of the baseline (``[]``: linear in the features, with a bias)
    :param activation_fn: activation of the hidden layers
    :param actor_bias: give the actor's output layer a bias
    :param bounded_actor: end the actor with :class:`BoxSquash`, so ``mu(s)`` stays inside the action
        Box (the paper's octopus actor has sigmoid outputs; its linear actors are unbounded)
    :param zero_init: start the linear actor's weights at 0, and the baseline's when it is linear too
        (linear methods' usual ``theta_0 = 0``; ``LinearPolicy``'s default) instead of PyTorch's
        default initialisation (needs ``net_arch=[]``; an MLP baseline keeps PyTorch's)
    :param features_extractor_class: features extractor (the actor and the baseline each get one): a
        class, or its name (``"TileCoding"``, ``"RBFFeatures"``, ``"FlattenExtractor"``, or a dotted
        path) as zoo YAML must give it; see ``sb3_pfpn.common.features.resolve_features_extractor``.
        ``"auto"``: chosen from the observation space by :func:`~sb3_pfpn.common.features.auto_features`
        (tile coding for small bounded boxes, the raw observation otherwise)
    :param features_extractor_kwargs: its keyword arguments (with ``"auto"``: overriding the chosen ones)
    :param normalize_images: divide image observations by 255
    """

    w: th.Tensor
    u: th.Tensor
    actor: _FeatureNet
    value_net: _FeatureNet

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule | None = None,
        net_arch: list[int] | None = None,
        value_net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        actor_bias: bool = True,
        bounded_actor: bool = False,
        zero_init: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] | str = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
    ) -> None:
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            raise TypeError(
                f"DPG needs a continuous 1-D spaces.Box action space (its actor is deterministic), got {action_space!r}"
            )
        if isinstance(features_extractor_class, str) and features_extractor_class == "auto":
            features_extractor_class, chosen = auto_features(observation_space)
            features_extractor_kwargs = {**chosen, **(features_extractor_kwargs or {})}
        super().__init__(
            observation_space,
            action_space,
            resolve_features_extractor(features_extractor_class),
            features_extractor_kwargs,
            normalize_images=normalize_images,
            squash_output=False,
        )
        self.net_arch = [64, 64] if net_arch is None else list(net_arch)
        self.value_net_arch = [64, 64] if value_net_arch is None else list(value_net_arch)
        self.activation_fn, self.actor_bias, self.bounded_actor = activation_fn, actor_bias, bounded_actor
        self.zero_init = zero_init
        if zero_init and self.net_arch:
            raise ValueError(
                "zero_init=True starts the actor's weights at 0, which leaves hidden layers symmetric (they never "
                f"learn): use it with a linear actor only (net_arch=[], got {self.net_arch}), e.g. LinearPolicy"
            )
        m = get_action_dim(action_space)
        actor_fe = self.make_features_extractor()
        layers = create_mlp(actor_fe.features_dim, m, self.net_arch, activation_fn)
        if not actor_bias:
            last = layers[-1]
            assert isinstance(last, nn.Linear)
            layers[-1] = nn.Linear(last.in_features, last.out_features, bias=False)
        if bounded_actor:
            if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
                raise ValueError(
                    f"bounded_actor=True needs finite action bounds, got {action_space!r}; pass bounded_actor=False"
                )
            layers.append(BoxSquash(action_space.low, action_space.high))
        self.actor = _FeatureNet(observation_space, actor_fe, nn.Sequential(*layers), normalize_images)
        value_fe = self.make_features_extractor()
        self.value_net = _FeatureNet(
            observation_space,
            value_fe,
            nn.Sequential(*create_mlp(value_fe.features_dim, 1, self.value_net_arch, activation_fn)),
            normalize_images,
        )
        self.features_extractor = actor_fe  # SB3's BaseModel attribute
        if zero_init:  # the linear networks; an MLP baseline keeps PyTorch's initialisation
            zeroed = [*self.actor.head.parameters(), *([] if self.value_net_arch else self.value_net.head.parameters())]
            with th.no_grad():
                for p in zeroed:
                    p.zero_()
        n = sum(p.numel() for p in self.actor.parameters())
        self.register_buffer("w", th.zeros(n))
        self.register_buffer("u", th.zeros(n))

    @property
    def n_actor_params(self) -> int:
        """``n``, the number of actor parameters (the size of ``w`` and ``u``)."""
        return int(self.w.numel())

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            value_net_arch=self.value_net_arch,
            activation_fn=self.activation_fn,
            actor_bias=self.actor_bias,
            bounded_actor=self.bounded_actor,
            zero_init=self.zero_init,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
        )
        return data

    @property
    def actor_params(self) -> list[th.Tensor]:
        """The actor's parameters ``theta`` in ``parameters()`` order (the order of ``w``), cached."""
        if "_actor_params" not in self.__dict__:
            self.__dict__["_actor_params"] = list(self.actor.parameters())
        return self.__dict__["_actor_params"]

    @property
    def value_params(self) -> list[th.Tensor]:
        """The baseline's parameters ``v`` in ``parameters()`` order, cached."""
        if "_value_params" not in self.__dict__:
            self.__dict__["_value_params"] = list(self.value_net.parameters())
        return self.__dict__["_value_params"]

    def set_training_mode(self, mode: bool) -> None:
        """SB3's train/eval switch; a no-op when no module depends on the mode (no dropout, no normalisation layer).

        SB3 calls it at every collection and every ``train()``, i.e. twice per step at ``train_freq=1``;
        a module walk each time cost 12% of an incremental update.
        """
        if "_mode_dependent" not in self.__dict__:
            kinds = (nn.modules.dropout._DropoutNd, nn.modules.batchnorm._NormBase)
            self.__dict__["_mode_dependent"] = any(isinstance(mod, kinds) for mod in self.modules())
        if self.__dict__["_mode_dependent"] and self.training != mode:
            super().set_training_mode(mode)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        """``mu_theta(s)``, ``(B, m)``."""
        return self.actor(obs)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.actor(observation)

    def predict_values(self, obs: PyTorchObs) -> th.Tensor:
        """``V^v(s)``, ``(B,)``."""
        return self.value_net(obs).squeeze(-1)

    def unflatten(self, vector: th.Tensor) -> dict[str, th.Tensor]:
        """Split a flat ``(n,)`` vector into per-parameter views shaped like the actor's parameters."""
        out, start = {}, 0
        for name, p in self.actor.named_parameters():
            out[name] = vector[start : start + p.numel()].view_as(p)
            start += p.numel()
        return out


class MlpPolicy(DPGPolicy):
    """Neural actor bounded to the action Box and MLP baseline (``net_arch``/``value_net_arch`` default ``[64, 64]``).

    :param args: as :class:`DPGPolicy`
    :param kwargs: as :class:`DPGPolicy`; ``bounded_actor`` defaults to ``True`` here
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("bounded_actor", True)
        super().__init__(*args, **kwargs)


class LinearPolicy(DPGPolicy):
    """Linear actor on fixed features, with a baseline chosen for them; its defaults are the settings that learn.

    ``mu_theta(s) = low + (tanh(theta^T phi(s)) + 1) / 2 (high - low)``; the baseline is
    ``V^v(s) = v^T phi(s) + b`` on tile codes (or any features you name) and an MLP on the raw
    observation (``value_net_arch="auto"``). Defaults (each a keyword argument; the paper's linear
    setting is ``bounded_actor=False, actor_bias=True, value_net_arch=[]`` with the features of
    your choice):

    - ``features_extractor_class="auto"``: tile coding (8 tilings of 6 tiles per dimension) on a
      bounded box of at most 4 dimensions, the raw observation otherwise
      (:func:`~sb3_pfpn.common.features.auto_features`);
    - ``value_net_arch="auto"``: ``[]`` (linear) unless the automatic features are the raw
      observation, then ``[64, 64]`` (:func:`auto_value_net_arch`; features you name keep the
      linear baseline). A deviation: the
      paper's baselines are linear in the features. The compatibility conditions constrain the
      advantage part ``phi(s, a)^T w`` only, so any baseline leaves the actor's gradient unbiased;
      a baseline linear in raw PyBullet observations cannot represent their value (on
      InvertedPendulumBulletEnv-v0 it did not balance the pole);
    - ``bounded_actor=True``: the output squashed into the action Box (a deviation: the paper's
      linear actors are unbounded and the env caps the actions; unbounded, ``mu`` leaves the Box
      while the stored actions are capped, and ``w`` drifts);
    - ``actor_bias=False``: the paper writes the linear actor ``theta^T phi(s)``; a bias is on in
      every state and follows the action gradient averaged over all states (on Pendulum-v1 it
      saturated the actor at one bound);
    - ``zero_init="auto"``: the weights start at 0 (linear methods' usual ``theta_0 = 0``), except
      with the automatic MLP baseline on the raw observation, where the actor keeps PyTorch's
      random start (``False``): on InvertedPendulumBulletEnv-v0 the zero start balanced the pole
      on none of 3 seeds at 50k steps (105, 118, 9), the random start on 3 of 5.

    :param args: as :class:`DPGPolicy`
    :param kwargs: as :class:`DPGPolicy`; ``net_arch`` is ``[]``; ``value_net_arch`` is ``"auto"``
        (above), ``[]`` or a list of hidden layers
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", "auto")
        kwargs.setdefault("bounded_actor", True)
        kwargs.setdefault("actor_bias", False)
        if kwargs.get("net_arch"):
            raise ValueError(
                "LinearPolicy's actor is linear in the features: net_arch must be [] (use MlpPolicy for hidden layers)"
            )
        kwargs["net_arch"] = []
        value_net_arch = kwargs.get("value_net_arch", "auto")
        if isinstance(value_net_arch, str):
            if value_net_arch != "auto":
                raise ValueError(f"value_net_arch must be 'auto' or a list of layer sizes, got {value_net_arch!r}")
            observation_space = kwargs["observation_space"] if "observation_space" in kwargs else args[0]
            value_net_arch = auto_value_net_arch(kwargs["features_extractor_class"], observation_space)
            zero_init_auto = not value_net_arch  # the raw-observation preset starts the actor at random
        else:
            zero_init_auto = True
        kwargs["value_net_arch"] = list(value_net_arch)
        zero_init = kwargs.get("zero_init", "auto")
        if isinstance(zero_init, str):
            if zero_init != "auto":
                raise ValueError(f"zero_init must be 'auto', True or False, got {zero_init!r}")
            kwargs["zero_init"] = zero_init_auto
        super().__init__(*args, **kwargs)


def auto_value_net_arch(
    features_extractor_class: type[BaseFeaturesExtractor] | str, observation_space: spaces.Space
) -> list[int]:
    """``LinearPolicy``'s ``value_net_arch="auto"``: ``[64, 64]`` where the automatic features are the raw observation.

    Features named by the caller (any class or name, ``FlattenExtractor`` included: the paper's
    bandit and linear settings) keep the linear baseline ``[]``; so do the automatic tile codes.

    :param features_extractor_class: the policy's ``features_extractor_class`` as given
    :param observation_space: the policy's observation space
    :return: hidden layers of the baseline
    """
    if isinstance(features_extractor_class, str) and features_extractor_class == "auto":
        chosen, _ = auto_features(observation_space)
        return [64, 64] if chosen is FlattenExtractor else []
    return []
