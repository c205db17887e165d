"""Reward terms: each maps the step's errors and motion to one number per robot, before its weight."""

from __future__ import annotations

import numpy as np

from neuroflyer.envs.config import RewardConfig


def tanh_kernel(error: np.ndarray, std: float) -> np.ndarray:
    """1 at zero error, falling to 0 over a few ``std``."""
    return 1.0 - np.tanh(error / std)


def progress(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """How much an error shrank during the step."""
    return previous - current


def squared_norm(x: np.ndarray, scale: float = 1.0) -> np.ndarray:
    return np.sum((x / scale) ** 2, axis=-1)


def reward_terms(
    cfg: RewardConfig,
    *,
    distance: np.ndarray,
    angle: np.ndarray,
    prev_distance: np.ndarray,
    prev_angle: np.ndarray,
    lin_vel: np.ndarray,
    ang_vel: np.ndarray,
    action: np.ndarray,
) -> dict[str, np.ndarray]:
    """The weighted terms, each (N,), already multiplied by ``cfg.scale``; the reward is their sum."""
    terms = {
        "position_coarse": cfg.position_coarse * tanh_kernel(distance, cfg.position_coarse_std),
        "position_fine": cfg.position_fine * tanh_kernel(distance, cfg.position_fine_std),
        "orientation_coarse": cfg.orientation_coarse * tanh_kernel(angle, cfg.orientation_coarse_std),
        "orientation_fine": cfg.orientation_fine * tanh_kernel(angle, cfg.orientation_fine_std),
        "position_progress": cfg.position_progress * progress(prev_distance, distance),
        "orientation_progress": cfg.orientation_progress * progress(prev_angle, angle),
        "lin_vel": cfg.lin_vel * squared_norm(lin_vel, 0.1),
        "ang_vel": cfg.ang_vel * squared_norm(ang_vel, 0.2),
        "action": cfg.action * squared_norm(action),
    }
    return {name: cfg.scale * value for name, value in terms.items()}
