"""Observation terms. The policy sees, in this order and all in the body frame:

====== ========================================== ======================
index  quantity                                   scale (ObservationConfig)
====== ========================================== ======================
0-2    linear velocity                            ``lin_vel`` m/s
3-5    angular velocity                           ``ang_vel`` rad/s
6-8    position error (goal minus robot)          ``position_error`` m
9-11   orientation error as a rotation vector     ``orientation_error`` rad
====== ========================================== ======================
"""

from __future__ import annotations

import numpy as np

from neuroflyer.envs.config import ObservationConfig
from neuroflyer.envs.mdp.state import RobotState
from neuroflyer.envs.rotations import rotate_inverse, rotation_vector_error

OBS_DIM = 12


def lin_vel_body(s: RobotState) -> np.ndarray:
    return rotate_inverse(s.quat, s.lin_vel)


def ang_vel_body(s: RobotState) -> np.ndarray:
    return s.ang_vel


def position_error_body(s: RobotState) -> np.ndarray:
    return rotate_inverse(s.quat, s.goal_pos - s.pos)


def orientation_error_body(s: RobotState) -> np.ndarray:
    return rotation_vector_error(s.quat, s.goal_quat)


def observation(s: RobotState, cfg: ObservationConfig) -> np.ndarray:
    """(N, 12) scaled observation."""
    raw = np.concatenate(
        [lin_vel_body(s), ang_vel_body(s), position_error_body(s), orientation_error_body(s)], -1
    )
    return raw / cfg.vector()


def unscale(obs: np.ndarray, cfg: ObservationConfig) -> np.ndarray:
    """Physical units back from a scaled observation (for classical controllers and diagnostics)."""
    return obs * cfg.vector()
