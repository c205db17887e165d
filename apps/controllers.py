"""The batched backends as controllers for ``neuroflyer.envs.fly``: ``reset()``, then obs -> actions.

``pd`` and ``torch`` are stateless; ``emulator`` carries the SDNN's state from one control step to the next,
as the network on Loihi 2 does. The Lava backends fly inside a process graph instead
(``neuroflyer.apps.closed_loop``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.apps.backends import BATCHED_BACKENDS
from neuroflyer.envs import EnvConfig
from neuroflyer.envs.episode import Controller
from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY


class EmulatorController(Controller):
    """The SDNN in the bit-exact fixed-point emulator: what Lava and Loihi 2 compute, for many robots at once.

    ``steps_per_control`` overrides the file's K (1 is the pipelined mode), as ``fly_lava_episodes`` allows.
    """

    def __init__(self, net_path: str | Path, batch: int = 1, steps_per_control: int | None = None):
        import dataclasses

        from neuroflyer.netx.emulator import Emulator
        from neuroflyer.netx.validate import load_actor

        net, meta = load_actor(net_path)  # the check every backend makes
        self.emulator = Emulator(net, batch=batch, meta=meta)
        if steps_per_control is not None:
            self.emulator.meta = dataclasses.replace(self.emulator.meta, steps_per_control=steps_per_control)

    def reset(self) -> None:
        """Zero the network state, as a freshly started Lava network is."""
        self.emulator.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.emulator.act(obs)


def make_controller(backend: str, path: str | Path | None, batch: int, env_cfg: EnvConfig) -> Controller:
    """A batched controller for ``batch`` robots. ``path`` is a checkpoint (torch) or a netx file (emulator)."""
    if backend == "pd":
        from neuroflyer.models.pd import PDController

        return PDController(env_cfg)
    path = Path(path) if path is not None else (DEFAULT_POLICY if backend == "torch" else DEFAULT_NET)
    if backend == "torch":
        from neuroflyer.models.actor import ActorController, load_policy

        return ActorController(load_policy(path).actor)
    if backend == "emulator":
        return EmulatorController(path, batch)
    raise ValueError(f"backend {backend!r} is not batched; choose one of {', '.join(BATCHED_BACKENDS)}")
