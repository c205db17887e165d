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


def time_out(step: np.ndarray, episode_length: int) -> np.ndarray:
    return step >= episode_length
