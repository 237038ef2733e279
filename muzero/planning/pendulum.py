"""Pendulum-v1's dynamics in closed form, batched: a known simulator to plan over.

The same arithmetic as gymnasium's `PendulumEnv.step` (g = 10, m = l = 1, dt = 0.05, torque in
[-2, 2], speed clipped to [-8, 8]) on M states at once: state (theta, theta_dot), theta = 0
upright; reward -(normalised theta^2 + 0.1 theta_dot^2 + 0.001 u^2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from muzero.planning.models import SimulatorModel
from muzero.planning.protocol import BoxSpace

GRAVITY = 10.0
MASS = 1.0
LENGTH = 1.0
DT = 0.05
MAX_SPEED = 8.0
MAX_TORQUE = 2.0


def angle_normalize(theta: np.ndarray) -> np.ndarray:
    """Angles [M] mapped into [-pi, pi)."""
    return ((theta + np.pi) % (2 * np.pi)) - np.pi


def pendulum_step(states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(states [M, 2] of (theta, theta_dot), torques [M, 1]) -> (next states [M, 2], rewards)."""
    theta, speed = states[:, 0], states[:, 1]
    u = np.clip(actions[:, 0], -MAX_TORQUE, MAX_TORQUE)
    cost = angle_normalize(theta) ** 2 + 0.1 * speed**2 + 0.001 * u**2
    accel = 3 * GRAVITY / (2 * LENGTH) * np.sin(theta) + 3.0 / (MASS * LENGTH**2) * u
    new_speed = np.clip(speed + accel * DT, -MAX_SPEED, MAX_SPEED)
    return np.stack([theta + new_speed * DT, new_speed], axis=1), -cost


def pendulum_model() -> SimulatorModel:
    """Pendulum-v1 as a planning model: states [M, 2], one torque in [-2, 2], no value."""
    return SimulatorModel(pendulum_step, BoxSpace(np.array([-MAX_TORQUE]), np.array([MAX_TORQUE])))


def pendulum_states(envs: list[Any], observations: Any = None) -> np.ndarray:
    """The states [B, 2] of B running Pendulum-v1 environments (their `unwrapped.state`)."""
    return np.stack([np.asarray(env.unwrapped.state, dtype=np.float64) for env in envs])
