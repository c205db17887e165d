"""Calibration data for converting an Astrobee actor: the observations the float actor sees flying Astrobee
closed loop (the Astrobee commands' calibrate stage; ``netx.convert`` itself only takes observations)."""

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
    """(n, OBS_DIM) observations the float ``actor`` (a torch module) saw: ``record_episodes`` one after the
    other."""
    episodes = record_episodes(actor, seeds, tasks, env_cfg)
    return episodes.reshape(-1, episodes.shape[-1])


def record_episodes(
    actor,
    seeds: Sequence[int] = range(CALIBRATION_SEED0, CALIBRATION_SEED0 + 100),
    tasks: Sequence[str] = TASKS,
    env_cfg: EnvConfig | None = None,
) -> np.ndarray:
    """(episodes, steps, OBS_DIM) observations the float ``actor`` (a torch module) saw flying: for each task
    in turn, the undock once, then each seed's episode (every seed of any other task)."""
    episodes = []
    for task in tasks:
        task_seeds = list(seeds)[:1] if task == "undock" else list(seeds)
        flown = fly(ActorController(actor), eval_env_config(task, env_cfg), task_seeds)
        episodes += [ep.observations for ep in flown]
    if len({len(e) for e in episodes}) != 1:
        raise ValueError(f"calibration episodes differ in length: {sorted({len(e) for e in episodes})}")
    return np.stack(episodes)


def calibrate(actor, recipe) -> np.ndarray:
    """(episodes, steps, 12) observations of the float ``actor`` flying Astrobee: the undock and
    ``recipe.calibration_seeds`` random goals from ``CALIBRATION_SEED0``."""
    return record_episodes(actor, range(CALIBRATION_SEED0, CALIBRATION_SEED0 + recipe.calibration_seeds))
