"""Termination terms. A failure ends the episode (``terminated``); running out of time only truncates it, so
PPO bootstraps the value there instead of treating the last state as terminal."""

from __future__ import annotations

import numpy as np


def out_of_bounds(distance: np.ndarray, max_distance: float) -> np.ndarray:
    return distance > max_distance


def non_finite(*arrays: np.ndarray) -> np.ndarray:
    """Robots whose simulated state blew up (NaN or inf anywhere in their row)."""
    bad = np.zeros(arrays[0].shape[0], dtype=bool)
    for a in arrays:
        bad |= ~np.isfinite(a).all(axis=-1)
    return bad


SUCCESS_POSITION_M = 0.02
"""Success: the episode ends closer than this to the goal position, m."""
SUCCESS_ORIENTATION_DEG = 1.0
"""Success: and closer than this to the goal attitude, degrees."""


def at_goal(distance_m, angle_deg):
    """Within the success tolerance (2 cm and 1 degree); elementwise on arrays."""
    return (np.asarray(distance_m) < SUCCESS_POSITION_M) & (np.asarray(angle_deg) < SUCCESS_ORIENTATION_DEG)


def time_out(step: np.ndarray, episode_length: int) -> np.ndarray:
    return step >= episode_length
