"""Flight conditions of one episode: action delay, actuator lag, sensor noise and the initial motion.

Each robot draws its own at every reset, from its episode's random stream, after its goal and dynamics (so a
seed keeps its goal whatever the conditions). A condition that is zero and not randomised draws nothing, which
keeps the ideal robot's flights, and every random stream, what they were before these conditions existed.

Sensor noise perturbs the state the observation is computed from (position, attitude, velocity, rate; see
``EnvConfig.obs_noise_*``), never the state rewards, terminations and scores read. A robot reset with a seed
draws its noise from that seed's stream, so an episode flies the same whether its robot is alone (the Lava
environment process) or one of a batch; robots reset without one (training) share the environment's stream.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.mdp.state import RobotState
from neuroflyer.envs.rotations import quat_from_rotation_vector, quat_mul

VELOCITY_NOISE_PER_S = 0.4
"""Matching velocity noise per unit of position noise (and rate per attitude noise), 1/s: the observation scales'
ratios (0.1 m/s : 0.25 m and 0.2 rad/s : 0.5 rad), so that every observation entry gets the same fraction of
its scale. 5 mm and 0.5 degrees come with 2 mm/s and 0.2 degrees/s, the order of a velocity that an IMU-aided
estimator such as Astrobee's EKF reports, far below what differencing two noisy fixes would give."""


@dataclass(frozen=True)
class Conditions:
    """One robot's conditions for one episode."""

    action_delay: int = 0
    """Control steps of delay."""
    actuator_tau: float = 0.0
    """Lag time constant, s."""
    noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Per-axis noise standard deviations: position m, attitude rad, velocity m/s, rate rad/s."""
    init_lin_vel: float = 0.0
    """Bound of the uniform initial velocity per axis, m/s."""
    init_ang_vel: float = 0.0
    """Bound of the uniform initial rate per axis, rad/s."""


def sample_conditions(cfg: EnvConfig, rng: np.random.Generator) -> Conditions:
    """The fixed conditions of ``cfg``, plus a draw of each randomised one when randomisation is on."""
    r = cfg.randomization
    delay, tau = cfg.action_delay, cfg.actuator_tau
    position, attitude_deg = cfg.obs_noise_position, cfg.obs_noise_attitude_deg
    lin, ang = cfg.init_lin_vel, cfg.init_ang_vel
    if r.enabled:
        if r.action_delay_range[1] > 0:
            delay += int(rng.integers(r.action_delay_range[0], r.action_delay_range[1] + 1))
        if r.actuator_tau_range[1] > 0:
            tau += rng.uniform(*r.actuator_tau_range)
        if r.obs_noise_position_range[1] > 0:
            position += rng.uniform(*r.obs_noise_position_range)
        if r.obs_noise_attitude_deg_range[1] > 0:
            attitude_deg += rng.uniform(*r.obs_noise_attitude_deg_range)
        lin, ang = lin + r.init_lin_vel, ang + r.init_ang_vel
    attitude = math.radians(attitude_deg)
    vel = VELOCITY_NOISE_PER_S * position if cfg.obs_noise_lin_vel is None else cfg.obs_noise_lin_vel
    rate = VELOCITY_NOISE_PER_S * attitude if cfg.obs_noise_ang_vel is None else cfg.obs_noise_ang_vel
    std = (float(position), float(attitude), float(vel), float(rate))
    return Conditions(int(delay), float(tau), std, float(lin), float(ang))


def initial_velocity(cond: Conditions, rng: np.random.Generator) -> np.ndarray:
    """(6,) MuJoCo free-joint velocity: world linear velocity, body rate, each uniform within its bound."""
    out = np.zeros(6)
    if cond.init_lin_vel > 0:
        out[:3] = rng.uniform(-cond.init_lin_vel, cond.init_lin_vel, 3)
    if cond.init_ang_vel > 0:
        out[3:] = rng.uniform(-cond.init_ang_vel, cond.init_ang_vel, 3)
    return out


def max_delay(cfg: EnvConfig) -> int:
    """The longest action delay any robot of ``cfg`` may get."""
    r = cfg.randomization
    return cfg.action_delay + (int(r.action_delay_range[1]) if r.enabled else 0)


def may_lag(cfg: EnvConfig) -> bool:
    r = cfg.randomization
    return cfg.actuator_tau > 0 or (r.enabled and r.actuator_tau_range[1] > 0)


class ObservationNoise:
    """Each robot's sensor noise for the current control step: one draw per step, whoever reads it.

    Args:
        num_envs: robots.
        shared: the stream of robots reset without a seed.
    """

    def __init__(self, num_envs: int, shared: np.random.Generator):
        self.std = np.zeros((num_envs, 4))
        """(N, 4) standard deviations: position, attitude, velocity, rate."""
        self.sample = np.zeros((num_envs, 12))
        """(N, 12) this step's noise: position (world), attitude (body rotation vector), velocity (world), rate."""
        self._shared = shared
        self._streams: list[np.random.Generator | None] = [None] * num_envs

    def reset(
        self, env_ids: np.ndarray, std: np.ndarray, streams: Sequence[np.random.Generator | None]
    ) -> None:
        """Give robots ``env_ids`` their episode's standard deviations and stream (None: the shared one)."""
        self.std[env_ids] = std
        self.sample[env_ids] = 0.0
        for i, stream in zip(env_ids, streams, strict=True):
            self._streams[i] = stream

    def draw(self, env_ids: np.ndarray) -> None:
        """New noise for robots ``env_ids``; robots without noise draw nothing (and keep a zero sample)."""
        env_ids = np.asarray(env_ids)
        noisy = env_ids[self.std[env_ids].any(axis=1)]
        if len(noisy) == 0:
            return
        z = np.empty((len(noisy), 12))
        shared = np.array([self._streams[i] is None for i in noisy])
        for k in np.flatnonzero(~shared):
            z[k] = self._streams[noisy[k]].standard_normal(12)
        if shared.any():
            z[shared] = self._shared.standard_normal((int(shared.sum()), 12))
        self.sample[noisy] = z * np.repeat(self.std[noisy], 3, axis=1)

    def perturb(self, s: RobotState) -> RobotState:
        """The state as the sensors report it this step (``s`` itself when no robot has noise)."""
        if not self.std.any():
            return s
        n = self.sample
        return RobotState(
            pos=s.pos + n[:, 0:3],
            quat=quat_mul(s.quat, quat_from_rotation_vector(n[:, 3:6])),
            lin_vel=s.lin_vel + n[:, 6:9],
            ang_vel=s.ang_vel + n[:, 9:12],
            goal_pos=s.goal_pos,
            goal_quat=s.goal_quat,
        )
