"""Gaussian-only policy kwargs are named as such, never answered with a misleading close match."""

from __future__ import annotations

import pytest
from stable_baselines3 import PPO, SAC

import sb3_pfpn  # noqa: F401  (the PFPN* aliases)
from sb3_pfpn.common.checks import check_unknown_kwargs


@pytest.mark.parametrize("algo", [PPO, SAC])
def test_log_std_init_is_called_gaussian_only_not_ortho_init(algo: type) -> None:
    with pytest.raises(TypeError, match="Gaussian-only") as info:
        algo("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(log_std_init=-1.0))
    assert "ortho_init" not in str(info.value).split("Accepted")[0]
    assert "did you mean" not in str(info.value)


def test_unknown_kwargs_keep_their_close_match_and_gaussian_ones_get_none() -> None:
    with pytest.raises(TypeError) as info:
        check_unknown_kwargs({"n_particle": 3, "log_std_init": 0.0}, ["n_particles", "ortho_init"], "P")
    message = str(info.value)
    assert "'n_particle' (did you mean 'n_particles'?)" in message
    assert "'log_std_init' (Gaussian-only)" in message


def test_discretized_policy_names_log_std_init_gaussian_only() -> None:
    with pytest.raises(TypeError, match="'log_std_init' \\(Gaussian-only\\)"):
        PPO("DiscretizedMlpPolicy", "Pendulum-v1", policy_kwargs=dict(log_std_init=-1.0))
