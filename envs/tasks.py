"""Goal sampling. Each episode seed fixes its goal (and, with randomisation on, its dynamics) on any machine:
numpy's PCG64 generator is platform independent."""

from __future__ import annotations

import numpy as np

from neuroflyer.envs.config import TaskConfig
from neuroflyer.envs.rotations import normalize


def sample_goal(
    cfg: TaskConfig, rng: np.random.Generator, difficulty: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """One goal (position (3,), quaternion (4,)) relative to the start at the origin with identity attitude.

    ``difficulty`` in (0, 1] shrinks the random goals' ranges for a training curriculum; the undock is fixed.
    """
    if cfg.name == "undock":
        return np.array([cfg.undock_distance, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])
    pos = rng.uniform(-1.0, 1.0, 3) * cfg.position_range * difficulty
    quat = normalize(np.concatenate([[1.0], rng.uniform(-1.0, 1.0, 3) * cfg.rotation_range * difficulty]))
    return pos, quat
