"""The controller protocol: what ``neuroflyer.envs.fly`` asks of whoever computes the actions.

    reset()                    before each episode: the state a fresh episode starts from
    actions = controller(obs)  (N, OBS_DIM) observations -> (N, ACTION_DIM) actions in [-1, 1], one row a robot
    episode_counts()           per robot, what it counted since ``reset`` (optional; ``fly`` adds it to each
                               episode's ``counts``)

Every batched backend is one: the PD law and the torch actor (``neuroflyer.models``), the SDNN in the bit-exact
emulator (``neuroflyer.netx.emulator_controller``). A plain callable ``obs -> actions`` flies too.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """A batched controller. Subclassing it explicitly inherits the defaults below."""

    def reset(self) -> None:
        """Start from the state a fresh episode needs (stateless controllers do nothing)."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """(N, OBS_DIM) observations -> (N, ACTION_DIM) actions."""
        raise NotImplementedError

    def episode_counts(self) -> list[dict]:
        """Per robot, what the controller counted since ``reset`` (``fly`` adds it to each Episode's ``counts``;
        the SDNN backends report their limit violations and SigmaDelta model there). Default: nothing."""
        return []
