"""Bad input gets a clear error naming the problem and the fix."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.envs import IdentityEnv

import sb3_pfpn  # noqa: F401
from sb3_pfpn import PFPNActorCriticPolicy

OBS = spaces.Box(-1.0, 1.0, (3,))


def build(action_space: spaces.Space, **kwargs) -> PFPNActorCriticPolicy:
    return PFPNActorCriticPolicy(OBS, action_space, lambda _: 3e-4, **kwargs)


def test_discrete_action_space_is_rejected() -> None:
    with pytest.raises(TypeError, match=r"spaces\.Box.*MlpPolicy"):
        build(spaces.Discrete(3))
    with pytest.raises(TypeError, match="continuous"):
        PPO("PFPNMlpPolicy", IdentityEnv(3))


def test_multi_dimensional_box_is_flattened() -> None:
    policy = build(spaces.Box(-1.0, 1.0, (2, 2)))  # m = 4 dimensions, as SB3's own policies flatten it
    assert policy.action_net.action_dim == 4
    with pytest.raises(ValueError, match="at least one entry"):
        build(spaces.Box(-1.0, 1.0, ()))


def test_infinite_bounds_need_an_action_range() -> None:
    with pytest.raises(ValueError, match=r"not finite.*action_range"):
        build(spaces.Box(-np.inf, np.inf, (2,)))
    with pytest.raises(ValueError, match="not finite"):
        build(spaces.Box(-1.0, 1.0, (2,)), action_range=(-np.inf, 1.0))
    build(spaces.Box(-np.inf, np.inf, (2,)), action_range=([-1.0, -2.0], [1.0, 2.0]))  # the fix works


def test_degenerate_bounds_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"degenerate in dimension\(s\) \[1\]"):
        build(spaces.Box(np.array([-1.0, 0.5], dtype=np.float32), np.array([1.0, 0.5], dtype=np.float32)))
    with pytest.raises(ValueError, match="shape"):
        build(spaces.Box(-1.0, 1.0, (2,)), action_range=([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]))


@pytest.mark.parametrize("n", [1, 0, -3, 2.5, True])
def test_bad_particle_counts(n: object) -> None:
    with pytest.raises(ValueError, match="n_particles must be an integer >= 2"):
        build(spaces.Box(-1.0, 1.0, (2,)), n_particles=n)


def test_bad_resample_knobs() -> None:
    with pytest.raises(ValueError, match="resample_interval"):
        build(spaces.Box(-1.0, 1.0, (2,)), resample_interval=0)
    with pytest.raises(ValueError, match=r"resample_threshold must lie in \(0, 1/n_particles\)"):
        build(spaces.Box(-1.0, 1.0, (2,)), n_particles=10, resample_threshold=0.2)


@pytest.mark.parametrize("algo", [PPO, A2C])
def test_use_sde_is_rejected(algo: type) -> None:
    with pytest.raises(ValueError, match="use_sde=False"):
        algo("PFPNMlpPolicy", "Pendulum-v1", use_sde=True)


def test_unknown_kwargs_are_named_with_a_suggestion() -> None:
    with pytest.raises(TypeError, match=r"'n_particle' \(did you mean 'n_particles'\?\)"):
        PPO("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(n_particle=5))
    with pytest.raises(TypeError, match="Gaussian-only options"):
        PPO("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(log_std_init=-1.0))


def test_bad_resample_options() -> None:
    with pytest.raises(ValueError, match=r"resample_targets must be one of \('live', 'all'\)"):
        build(spaces.Box(-1.0, 1.0, (2,)), resample_targets="top3")


@pytest.mark.parametrize("algo_name", ["SAC", "TQC"])  # the off-policy algorithms with a gSDE switch
def test_off_policy_use_sde_is_rejected(algo_name: str) -> None:
    import sb3_contrib
    import stable_baselines3

    algo = getattr(stable_baselines3, algo_name, None) or getattr(sb3_contrib, algo_name)
    with pytest.raises(ValueError, match="use_sde=False"):
        algo("PFPNMlpPolicy", "Pendulum-v1", use_sde=True)


def test_squashed_policies_refuse_bad_spaces() -> None:
    from sb3_pfpn.sac.policies import PFPNSACPolicy
    from sb3_pfpn.td3.policies import PFPNTD3Policy

    for cls in (PFPNSACPolicy, PFPNTD3Policy):
        with pytest.raises(ValueError, match="not finite"):
            cls(OBS, spaces.Box(-np.inf, np.inf, (2,)), lambda _: 3e-4)
        with pytest.raises(TypeError, match=r"spaces\.Box"):
            cls(OBS, spaces.Discrete(2), lambda _: 3e-4)


def test_bad_temperature_and_kwargs_off_policy() -> None:
    from stable_baselines3 import SAC, TD3

    with pytest.raises(ValueError, match="temperature must be > 0"):
        SAC("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(temperature=0.0))
    with pytest.raises(TypeError, match=r"'temperature'"):
        TD3("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(temperature=1.0))  # deterministic actor: no temperature
    with pytest.raises(TypeError, match="Gaussian-only options"):
        SAC("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(log_std_init=-2))
    with pytest.raises(TypeError, match=r"did you mean 'n_critics'"):
        SAC("PFPNMlpPolicy", "Pendulum-v1", policy_kwargs=dict(n_critic=3))
