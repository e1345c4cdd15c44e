"""PFPN policies for sb3-contrib's RecurrentPPO (LSTM actor-critic)."""

from __future__ import annotations

from typing import Any

from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN

from sb3_pfpn.common.policies import PFPNOnPolicyMixin

__all__ = ["PFPNRecurrentActorCriticCnnPolicy", "PFPNRecurrentActorCriticPolicy", "PFPNRecurrentMultiInputActorCriticPolicy"]


class PFPNRecurrentActorCriticPolicy(PFPNOnPolicyMixin, RecurrentActorCriticPolicy):
    """LSTM actor-critic whose actor head is a PFPN (see :class:`~sb3_pfpn.common.policies.PFPNOnPolicyMixin`).

    SB3-contrib builds the LSTMs after ``_build`` and then recreates the optimizer over all
    parameters, particle head included.
    """

    sb3_policy = RecurrentActorCriticPolicy


class PFPNRecurrentActorCriticCnnPolicy(PFPNRecurrentActorCriticPolicy):
    """:class:`PFPNRecurrentActorCriticPolicy` with ``NatureCNN`` (image observations).

    :param args: as :class:`PFPNRecurrentActorCriticPolicy`
    :param features_extractor_class: ``NatureCNN`` by default
    :param kwargs: as :class:`PFPNRecurrentActorCriticPolicy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class PFPNRecurrentMultiInputActorCriticPolicy(PFPNRecurrentActorCriticPolicy):
    """:class:`PFPNRecurrentActorCriticPolicy` with ``CombinedExtractor`` (dict observations).

    :param args: as :class:`PFPNRecurrentActorCriticPolicy`
    :param features_extractor_class: ``CombinedExtractor`` by default
    :param kwargs: as :class:`PFPNRecurrentActorCriticPolicy`
    """

    def __init__(self, *args: Any, features_extractor_class: type = CombinedExtractor, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)
