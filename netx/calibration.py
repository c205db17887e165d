"""Calibration data for the conversion: the observations the float actor sees flying closed loop."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from neuroflyer.envs import TASKS, EnvConfig, eval_env_config, fly
from neuroflyer.models.actor import ActorController

CALIBRATION_SEED0 = 6000
"""First calibration seed. Evaluation starts at 100000 (``neuroflyer eval --seed-offset``'s documented use),
the shipped policy's tests at 200000, so calibration never sees an evaluation episode."""


def record_observations(
    actor,
    seeds: Sequence[int] = range(CALIBRATION_SEED0, CALIBRATION_SEED0 + 100),
    tasks: Sequence[str] = TASKS,
    env_cfg: EnvConfig | None = None,
) -> np.ndarray:
    """(n, OBS_DIM) observations the float ``actor`` (a torch module) saw: the undock once, then each seed's
    random goal (every seed of any other task)."""
    chunks = []
    for task in tasks:
        task_seeds = list(seeds)[:1] if task == "undock" else list(seeds)
        for ep in fly(ActorController(actor), eval_env_config(task, env_cfg), task_seeds):
            chunks.append(ep.observations)
    return np.concatenate(chunks, axis=0)
