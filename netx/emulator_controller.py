"""The SDNN in the bit-exact fixed-point emulator as a batched controller for ``neuroflyer.envs.fly``.

It carries the network's state from one control step to the next, as the network on Loihi 2 does; ``act``
feeds it what the Lava closed loop feeds it (``neuroflyer.processes.closed_loop``), so the two fly bit for bit
alike. The emulator backend, the frontier, the fine-tuning rollouts and the replay of a Lava episode's counts
all fly through it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from neuroflyer.envs.controller import Controller
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL


class EmulatorController(Controller):
    """``emulator.act`` as a controller: ``reset()`` zeroes the network, ``obs -> actions`` is one control step.

    Each episode's ``counts`` get the SigmaDelta model's name and the values beyond Loihi 2's widths.
    """

    def __init__(self, emulator: Emulator):
        self.emulator = emulator

    @classmethod
    def from_file(
        cls,
        net_path: str | Path,
        batch: int = 1,
        steps_per_control: int | None = None,
        sigma_delta: str = DEFAULT_MODEL,
    ) -> EmulatorController:
        """A converted actor's netx file, checked as every backend checks it (``netx.validate.load_actor``).

        ``steps_per_control`` overrides the file's K (1 is the pipelined mode), as the Lava closed loop allows;
        ``sigma_delta`` picks the SigmaDelta arithmetic (``neuroflyer.netx.sigma_delta``; default ``chip``, what
        Loihi 2 computes).
        """
        from neuroflyer.netx.validate import load_actor

        net, meta = load_actor(net_path)
        if steps_per_control is not None:
            meta = dataclasses.replace(meta, codec=meta.codec.replace(steps_per_control=steps_per_control))
        return cls(Emulator(net, batch=batch, sigma_delta=sigma_delta, meta=meta))

    def reset(self) -> None:
        """Zero the network state, as a freshly started Lava network is."""
        self.emulator.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.emulator.act(obs)

    def episode_counts(self) -> list[dict]:
        """Per robot: ``sigma_delta_model`` and the limit violations since ``reset`` (``limit_violations``, the
        total, and ``limit_violations_by_layer``)."""
        limits = self.emulator.limit_violations()
        model = self.emulator.sigma_delta
        return [{"sigma_delta_model": model, **limits.robot(b)} for b in range(self.emulator.batch)]


def replay_counts(
    net_path: str | Path, observations: np.ndarray, steps_per_control: int, sigma_delta: str = DEFAULT_MODEL
) -> dict:
    """The emulator's ``episode_counts`` of one robot for an episode flown elsewhere (a Lava run).

    The episode's observations go through ``act``, which feeds the network exactly what the Lava closed loop
    fed it (the two are bit-exact), so the counts are those of the network inside that run, hidden layers
    included, which no host process sees.
    """
    controller = EmulatorController.from_file(net_path, 1, steps_per_control, sigma_delta)
    for obs in np.asarray(observations):
        controller(obs[None])
    return controller.episode_counts()[0]
