"""PFPN policies for sb3-contrib's RecurrentPPO (LSTM actor-critic)."""

from __future__ import annotations

from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN

from sb3_pfpn.common.policies import PFPNOnPolicyMixin

__all__ = ["PFPNRecurrentActorCriticCnnPolicy", "PFPNRecurrentActorCriticPolicy", "PFPNRecurrentMultiInputActorCriticPolicy"]


class PFPNRecurrentActorCriticPolicy(PFPNOnPolicyMixin, RecurrentActorCriticPolicy):  # type: ignore[misc]  # action_net, action_dist narrowed
    """LSTM actor-critic whose actor head is a PFPN (see :class:`~sb3_pfpn.common.policies.PFPNOnPolicyMixin`).

    SB3-contrib builds the LSTMs after ``_build`` and then recreates the optimizer over all
    parameters, particle head included.
    """

    sb3_policy = RecurrentActorCriticPolicy


class PFPNRecurrentActorCriticCnnPolicy(PFPNRecurrentActorCriticPolicy):
    """:class:`PFPNRecurrentActorCriticPolicy` with ``NatureCNN`` by default (image observations)."""

    default_features_extractor = NatureCNN


class PFPNRecurrentMultiInputActorCriticPolicy(PFPNRecurrentActorCriticPolicy):
    """:class:`PFPNRecurrentActorCriticPolicy` with ``CombinedExtractor`` by default (dict observations)."""

    default_features_extractor = CombinedExtractor
