"""DISCRETE baseline: a categorical over fixed, uniform bins per action dimension.

Tang & Agrawal, "Discretizing Continuous Action Space for On-Policy Optimization"
(AAAI 2020, arXiv 1901.10500), the DISCRETE baseline of the PFPN paper (docs/algorithms/discrete.md):
dimension ``j`` can take the ``n_bins`` values ``low_j + i (high_j - low_j) / (n_bins - 1)``,
``i = 0 .. n_bins - 1``, each dimension an independent categorical whose logits come from the
policy network. Unlike PFPN the atoms never move and have no width.

The policies extend SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` through
``_build`` only: the distribution is a :class:`MultiCategoricalDistribution` over the bins, so SB3
builds the logits layer and its initialisation itself. The rollout buffer stores the *action
values* (what the env received); :meth:`DiscretizedDistribution.log_prob` maps them back to
their bins.
"""

from __future__ import annotations

import inspect
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import MultiCategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.common.type_aliases import Schedule
from torch import nn
from torch.distributions import Categorical

from sb3_pfpn.common.checks import check_box_space, check_unknown_kwargs
from sb3_pfpn.common.options import GAUSSIAN_ONLY_KWARGS
from sb3_pfpn.common.particle_layout import ordinal_logits

__all__ = [
    "DiscretizedActorCriticCnnPolicy",
    "DiscretizedActorCriticPolicy",
    "DiscretizedDistribution",
    "DiscretizedMultiInputActorCriticPolicy",
    "DiscretizedOnPolicyMixin",
    "uniform_bins",
]

_POSITIONAL = frozenset({"self", "observation_space", "action_space", "lr_schedule", "args", "kwargs"})


def uniform_bins(low: np.ndarray, high: np.ndarray, n_bins: int) -> np.ndarray:
    """The bin values of every dimension.

    :param low: lower bounds, shape ``(m,)``
    :param high: upper bounds, shape ``(m,)``
    :param n_bins: bins per dimension, >= 2
    :return: ``(m, n_bins)``, row ``j`` is ``low_j + i (high_j - low_j) / (n_bins - 1)``
    """
    i = np.arange(n_bins, dtype=np.float64)
    return low[:, None] + i[None, :] * ((high - low) / (n_bins - 1))[:, None]


class DiscretizedDistribution(MultiCategoricalDistribution):
    """SB3 adapter: ``m`` independent categoricals over fixed uniform bins, acting in action units.

    One batched ``torch`` :class:`~torch.distributions.Categorical` with logits ``(B, m, n_bins)``
    (SB3's multi-categorical keeps a list of ``m`` of them).

    :param low: lower bounds of the bins, shape ``(m,)``
    :param high: upper bounds of the bins, shape ``(m,)``
    :param n_bins: bins per dimension, >= 2
    :param ordinal: Tang & Agrawal's ordinal logits over the bins
        (:func:`~sb3_pfpn.common.particle_layout.ordinal_logits`; ``False``: free logits)
    """

    distribution: Categorical  # type: ignore[assignment]

    def __init__(self, low: np.ndarray, high: np.ndarray, n_bins: int, ordinal: bool = False) -> None:
        super().__init__([n_bins] * len(low))
        self.n_bins, self.ordinal = n_bins, ordinal
        self.action_dim = len(low)
        self._low = th.as_tensor(low, dtype=th.float32)
        self._step = th.as_tensor((high - low) / (n_bins - 1), dtype=th.float32)
        self._table = th.as_tensor(uniform_bins(low, high, n_bins), dtype=th.float32)  # (m, n_bins)
        self._dims = th.arange(self.action_dim)

    def proba_distribution_net(self, latent_dim: int) -> nn.Module:
        """The logits layer: ``(B, latent_dim) -> (B, m * n_bins)``."""
        return nn.Linear(latent_dim, self.action_dim * self.n_bins)

    def proba_distribution(self, action_logits: th.Tensor) -> DiscretizedDistribution:
        """Set the logits ``(B, m * n_bins)``."""
        if self._low.device != action_logits.device:
            device = action_logits.device
            self._low, self._step = self._low.to(device), self._step.to(device)
            self._table, self._dims = self._table.to(device), self._dims.to(device)
        logits = action_logits.view(-1, self.action_dim, self.n_bins)
        self.distribution = Categorical(logits=ordinal_logits(logits) if self.ordinal else logits)
        return self

    def bins_to_actions(self, bins: th.Tensor) -> th.Tensor:
        """Bin indices ``(B, m)`` (int) to action values ``(B, m)`` (float32, exactly the bin table's)."""
        return self._table[self._dims, bins]

    def actions_to_bins(self, actions: th.Tensor) -> th.Tensor:
        """Action values ``(B, m)`` to the indices ``(B, m)`` of their nearest bins (clipped into range)."""
        return th.round((actions - self._low) / self._step).clamp_(0, self.n_bins - 1).long()

    def log_prob(self, actions: th.Tensor) -> th.Tensor:
        """Log-probability ``(B,)`` of action values ``(B, m)`` (each read as its nearest bin)."""
        return self.distribution.log_prob(self.actions_to_bins(actions)).sum(dim=-1)

    def entropy(self) -> th.Tensor:
        """Entropy ``(B,)``: the sum of the per-dimension categorical entropies."""
        return self.distribution.entropy().sum(dim=-1)

    def sample(self) -> th.Tensor:
        """Action values ``(B, m)`` of sampled bins."""
        return self.bins_to_actions(self.distribution.sample())

    def mode(self) -> th.Tensor:
        """Action values ``(B, m)`` of the most probable bins."""
        return self.bins_to_actions(th.argmax(self.distribution.logits, dim=-1))


class DiscretizedOnPolicyMixin:
    """The DISCRETE part of an on-policy actor-critic policy; put it before the SB3 class in the bases.

    :param observation_space: observation space
    :param action_space: action space, a finite 1-D ``spaces.Box``
    :param lr_schedule: learning-rate schedule
    :param n_bins: bins per action dimension, an int >= 2 (Tang & Agrawal use 11; the PFPN
        reference went up to 200)
    :param action_range: ``(low, high)`` to spread the bins over instead of the Box bounds
        (required when those are infinite)
    :param ordinal: Tang & Agrawal's ordinal parameterisation: with ``s_k = sigmoid(l_k)``, bin
        ``j`` gets the logit ``sum_{k <= j} log s_k + sum_{k > j} log(1 - s_k)`` (their paper's
        choice for PPO; ``False``: SB3's ``MultiCategorical`` over free logits, the PFPN paper's
        DISCRETE baseline)
    :param kwargs: the SB3 policy's own arguments (``net_arch``, ``activation_fn``,
        ``ortho_init``, ...); the Gaussian-only ones and ``use_sde`` are refused
    """

    sb3_policy: ClassVar[type[ActorCriticPolicy]] = ActorCriticPolicy
    default_features_extractor: ClassVar[type | None] = None
    action_dist: DiscretizedDistribution

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        n_bins: int = 11,
        action_range: tuple[Any, Any] | None = None,
        ordinal: bool = False,
        **kwargs: Any,
    ) -> None:
        owner = type(self).__name__
        if isinstance(n_bins, bool) or not isinstance(n_bins, (int, np.integer)) or n_bins < 2:
            raise ValueError(f"n_bins must be an integer >= 2 (Tang & Agrawal use 11), got {n_bins!r}")
        if self.default_features_extractor is not None:
            kwargs.setdefault("features_extractor_class", self.default_features_extractor)
        known = set(inspect.signature(self.sb3_policy.__init__).parameters) - _POSITIONAL - GAUSSIAN_ONLY_KWARGS
        check_unknown_kwargs(
            {k: v for k, v in kwargs.items() if k not in known}, known | {"n_bins", "action_range", "ordinal"}, owner
        )
        if not isinstance(ordinal, (bool, np.bool_)):
            raise ValueError(f"ordinal must be True or False, got {ordinal!r}")
        if kwargs.get("use_sde", False):
            raise ValueError(
                "use_sde=True (gSDE) perturbs a Gaussian mean; a discretized policy explores by sampling its bins. "
                "Set use_sde=False (the default) in the algorithm."
            )
        low, high = check_box_space(action_space, action_range, owner="Discretized policies", flatten=False)
        self.n_bins, self.action_range, self.ordinal = int(n_bins), action_range, bool(ordinal)
        self._bin_low, self._bin_high = low, high
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)  # type: ignore[call-arg]

    def _build(self, lr_schedule: Schedule) -> None:
        """SB3's ``_build`` with the bins' distribution in place of the Gaussian."""
        self.action_dist = DiscretizedDistribution(self._bin_low, self._bin_high, self.n_bins, self.ordinal)
        super()._build(lr_schedule)  # type: ignore[misc]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        for key in GAUSSIAN_ONLY_KWARGS:
            data.pop(key, None)
        data.update(n_bins=self.n_bins, action_range=self.action_range, ordinal=self.ordinal)
        return data

    @property
    def bins(self) -> np.ndarray:
        """The action values of the bins, ``(m, n_bins)``."""
        return uniform_bins(self._bin_low, self._bin_high, self.n_bins)


class DiscretizedActorCriticPolicy(DiscretizedOnPolicyMixin, ActorCriticPolicy):  # type: ignore[misc]  # action_dist narrowed
    """Actor-critic policy (PPO, A2C) acting on fixed uniform bins per dimension (the DISCRETE baseline).

    See :class:`DiscretizedOnPolicyMixin` for the arguments.
    """


class DiscretizedActorCriticCnnPolicy(DiscretizedActorCriticPolicy):
    """:class:`DiscretizedActorCriticPolicy` with SB3's ``NatureCNN`` features extractor by default."""

    default_features_extractor = NatureCNN


class DiscretizedMultiInputActorCriticPolicy(DiscretizedActorCriticPolicy):
    """:class:`DiscretizedActorCriticPolicy` with SB3's ``CombinedExtractor`` by default (dict observations)."""

    default_features_extractor = CombinedExtractor
