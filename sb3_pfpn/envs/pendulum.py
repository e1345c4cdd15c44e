"""The continuous inverted pendulum of Doya (2000), as used by Degris et al. (2012) and Silver et al. (2014).

State ``(theta, omega)``: the angle from upright, wrapped to ``[-pi, pi)``, and the angular
velocity, capped at ``+-5 pi / 2``. Action: a torque in ``[-5, 5]`` (capped). Dynamics
``m l^2 theta'' = -mu omega + m g l sin(theta) + u`` with ``m = l = 1``, ``g = 9.8``,
``mu = 0.01``, integrated over ``dt = 0.01`` s per step (one classical Runge-Kutta step).
Reward ``cos(theta)`` per step; no termination; episodes start hanging horizontally
(``theta = pi / 2``, at rest) or, with ``random_start=True``, at a uniform angle. The registered
id ``sb3_pfpn/InvertedPendulumSwingUp-v0`` cuts episodes at 5000 steps, as the DPG paper does.

MushroomRL ships the same task (``mushroom_rl.environments.InvertedPendulum``, same constants,
integrated with ``scipy.integrate.odeint``); this gymnasium version lets SB3 and MushroomRL run
on one environment for the speed comparison (``sb3_pfpn.experiments.cost.dpg_loop``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["InvertedPendulumSwingUpEnv"]


class InvertedPendulumSwingUpEnv(gym.Env):
    """Torque-limited pendulum swing-up and balance (Doya 2000).

    :param random_start: start at a uniform angle instead of horizontal
    :param mass: pendulum mass ``m``
    :param length: pendulum length ``l``
    :param gravity: ``g``
    :param friction: friction coefficient ``mu``
    :param max_torque: torque bound (actions are capped to ``[-max_torque, max_torque]``)
    :param dt: seconds per step
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        random_start: bool = False,
        mass: float = 1.0,
        length: float = 1.0,
        gravity: float = 9.8,
        friction: float = 1e-2,
        max_torque: float = 5.0,
        dt: float = 0.01,
    ) -> None:
        if not (mass > 0 and length > 0 and max_torque > 0 and dt > 0):
            raise ValueError(f"mass, length, max_torque and dt must be positive, got {mass}, {length}, {max_torque}, {dt}")
        self.random_start, self.dt = random_start, dt
        self.mass, self.length, self.gravity, self.friction = mass, length, gravity, friction
        self.max_torque = max_torque
        self.max_omega = 5.0 / 2.0 * math.pi
        high = np.array([math.pi, self.max_omega], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-max_torque, max_torque, shape=(1,), dtype=np.float32)
        self.theta, self.omega = math.pi / 2, 0.0

    def _accel(self, theta: float, omega: float, torque: float) -> float:
        omega = min(max(omega, -self.max_omega), self.max_omega)
        inertia = self.mass * self.length**2
        return (-self.friction * omega + self.mass * self.gravity * self.length * math.sin(theta) + torque) / inertia

    def _obs(self) -> np.ndarray:
        return np.array([self.theta, self.omega], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.theta = float(self.np_random.uniform(-math.pi, math.pi)) if self.random_start else math.pi / 2
        self.omega = 0.0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        torque = min(max(float(np.asarray(action).reshape(-1)[0]), -self.max_torque), self.max_torque)
        th0, om0, h = self.theta, self.omega, self.dt
        # classical Runge-Kutta on (theta' = omega, omega' = accel)
        k1t, k1o = om0, self._accel(th0, om0, torque)
        k2t, k2o = om0 + h / 2 * k1o, self._accel(th0 + h / 2 * k1t, om0 + h / 2 * k1o, torque)
        k3t, k3o = om0 + h / 2 * k2o, self._accel(th0 + h / 2 * k2t, om0 + h / 2 * k2o, torque)
        k4t, k4o = om0 + h * k3o, self._accel(th0 + h * k3t, om0 + h * k3o, torque)
        theta = th0 + h / 6 * (k1t + 2 * k2t + 2 * k3t + k4t)
        omega = om0 + h / 6 * (k1o + 2 * k2o + 2 * k3o + k4o)
        self.theta = (theta + math.pi) % (2 * math.pi) - math.pi
        self.omega = min(max(omega, -self.max_omega), self.max_omega)
        return self._obs(), math.cos(self.theta), False, False, {}
