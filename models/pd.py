"""The classical baseline: a saturated body-frame PD wrench controller.

    F   = m * (kp_pos * e_p - kd_vel * v)          (body frame, N)
    tau = I * (kp_att * r   - kd_rate * omega)     (body frame, N m)
    a   = clip([F, tau] / limits, -1, 1)

with e_p the position error, r the rotation-vector error, v and omega the body velocities, all read back from
the scaled observation. Dividing by mass and inertia makes the gains natural frequencies: per axis the loop is
x'' = kp e - kd x', critically damped when kd = 2 sqrt(kp).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.controller import Controller
from neuroflyer.envs.mdp.observations import unscale


@dataclass(frozen=True)
class PDGains:
    """Gains per unit mass / inertia."""

    kp_pos: float = 0.2
    """Position stiffness, 1/s^2 (natural frequency sqrt(kp) rad/s)."""
    kd_vel: float = 0.9
    """Velocity damping, 1/s."""
    kp_att: float = 1.0
    """Attitude stiffness, 1/s^2."""
    kd_rate: float = 2.0
    """Angular-rate damping, 1/s."""


class PDController(Controller):
    """Batched: maps (N, 12) scaled observations to (N, 6) normalised actions."""

    def __init__(self, env_cfg: EnvConfig | None = None, gains: PDGains | None = None):
        self.env_cfg = env_cfg or EnvConfig()
        self.gains = gains or PDGains()
        robot = self.env_cfg.robot
        self._limits = robot.gear
        self._mass = robot.mass
        self._inertia = np.asarray(robot.inertia)

    def reset(self) -> None:
        """Stateless; present so every controller resets the same way."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = unscale(np.asarray(obs, dtype=np.float64), self.env_cfg.observation)
        v, w, e_p, e_r = x[:, 0:3], x[:, 3:6], x[:, 6:9], x[:, 9:12]
        g = self.gains
        force = self._mass * (g.kp_pos * e_p - g.kd_vel * v)
        torque = self._inertia * (g.kp_att * e_r - g.kd_rate * w)
        return np.clip(np.concatenate([force, torque], axis=1) / self._limits, -1.0, 1.0)
