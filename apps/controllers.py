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
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL


class EmulatorController(Controller):
    """The SDNN in the bit-exact fixed-point emulator: what Lava computes, for many robots at once.

    ``steps_per_control`` overrides the file's K (1 is the pipelined mode), as ``fly_lava_episodes`` allows.
    ``sigma_delta`` picks the SigmaDelta arithmetic (``neuroflyer.netx.sigma_delta``; default ``chip``, what
    Loihi 2 computes). Each episode's ``counts`` get the model's name and the values beyond Loihi 2's widths.
    """

    def __init__(
        self,
        net_path: str | Path,
        batch: int = 1,
        steps_per_control: int | None = None,
        sigma_delta: str = DEFAULT_MODEL,
    ):
        import dataclasses

        from neuroflyer.netx.emulator import Emulator
        from neuroflyer.netx.validate import load_actor

        net, meta = load_actor(net_path)  # the check every backend makes
        self.emulator = Emulator(net, batch=batch, sigma_delta=sigma_delta, meta=meta)
        if steps_per_control is not None:
            codec = meta.codec.replace(steps_per_control=steps_per_control)
            self.emulator.meta = dataclasses.replace(meta, codec=codec)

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
    controller = EmulatorController(net_path, 1, steps_per_control, sigma_delta)
    for obs in np.asarray(observations):
        controller(obs[None])
    return controller.episode_counts()[0]


def make_controller(
    backend: str,
    path: str | Path | None,
    batch: int,
    env_cfg: EnvConfig,
    steps_per_control: int | None = None,
) -> Controller:
    """A batched controller for ``batch`` robots. ``path`` is a checkpoint (torch) or a netx file (emulator);
    ``steps_per_control`` overrides the emulator's K."""
    if backend == "pd":
        from neuroflyer.models.pd import PDController

        return PDController(env_cfg)
    path = Path(path) if path is not None else (DEFAULT_POLICY if backend == "torch" else DEFAULT_NET)
    if backend == "torch":
        from neuroflyer.models.actor import ActorController, load_policy

        return ActorController(load_policy(path).actor)
    if backend == "emulator":
        return EmulatorController(path, batch, steps_per_control)
    raise ValueError(f"backend {backend!r} is not batched; choose one of {', '.join(BATCHED_BACKENDS)}")
