"""Batched controllers behind one interface: ``reset()``, then ``controller(obs (N, 12)) -> actions (N, 6)``.

``pd`` and ``torch`` are stateless; ``emulator`` carries the SDNN's state from one control step to the next,
as the network on Loihi 2 does. The Lava backends fly inside a process graph instead (``neuroflyer.apps.graph``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from neuroflyer.envs import EnvConfig

BATCHED_BACKENDS = ("pd", "torch", "emulator")
LAVA_BACKENDS = ("lava-cpu", "loihi2")
BACKENDS = BATCHED_BACKENDS + LAVA_BACKENDS

DEFAULT_POLICY = Path(__file__).resolve().parent.parent / "models" / "policies" / "astrobee_ppo.pt"
"""The shipped policy (``models/policies/``; its README gives the command and seed that made it)."""
DEFAULT_NET = DEFAULT_POLICY.with_name("astrobee_sdnn.net")
"""The shipped SDNN, exported from the shipped policy."""


class Controller(Protocol):
    def reset(self) -> None: ...

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


class TorchController:
    """The float ANN, exactly as trained (actions clipped to the actuator range)."""

    def __init__(self, policy_path: str | Path):
        import torch

        from neuroflyer.models.actor import load_policy

        self._torch = torch
        self.policy = load_policy(policy_path)

    def reset(self) -> None:
        """Stateless."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with self._torch.no_grad():
            out = self.policy.actor(self._torch.as_tensor(obs, dtype=self._torch.float32))
        return np.clip(out.numpy().astype(np.float64), -1.0, 1.0)


class EmulatorController:
    """The SDNN in the bit-exact fixed-point emulator: what Lava and Loihi 2 compute, for many robots at once.

    ``steps_per_control`` overrides the file's K (1 is the pipelined mode), as ``fly_lava_episodes`` allows.
    """

    def __init__(self, net_path: str | Path, batch: int = 1, steps_per_control: int | None = None):
        import dataclasses

        from neuroflyer.netx.emulator import Emulator

        self.emulator = Emulator.from_file(net_path, batch=batch)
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
        return TorchController(path)
    if backend == "emulator":
        return EmulatorController(path, batch)
    raise ValueError(f"backend {backend!r} is not batched; choose one of {', '.join(BATCHED_BACKENDS)}")
