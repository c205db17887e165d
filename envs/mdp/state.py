"""The batched kinematic state that every MDP term reads."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RobotState:
    """Pose, velocity and goal of N robots, as MuJoCo's free joint stores them."""

    pos: np.ndarray
    """(N, 3) world position, m."""
    quat: np.ndarray
    """(N, 4) world-from-body attitude quaternion (w, x, y, z)."""
    lin_vel: np.ndarray
    """(N, 3) linear velocity in the world frame (MuJoCo's qvel[0:3]), m/s."""
    ang_vel: np.ndarray
    """(N, 3) angular velocity in the body frame (MuJoCo's qvel[3:6]), rad/s."""
    goal_pos: np.ndarray
    """(N, 3) goal position, world frame, m."""
    goal_quat: np.ndarray
    """(N, 4) goal attitude."""

    @classmethod
    def from_qpos_qvel(cls, qpos, qvel, goal_pos, goal_quat) -> RobotState:
        return cls(qpos[:, 0:3], qpos[:, 3:7], qvel[:, 0:3], qvel[:, 3:6], goal_pos, goal_quat)
