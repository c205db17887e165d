"""The backends that fly an episode: the one list every command takes its choices from, and how each flies.

A batched backend is a controller (``neuroflyer.envs.Controller``) flown by ``neuroflyer.envs.fly``, many robots
at once; a Lava backend flies one robot per run inside the closed-loop process graph
(``neuroflyer.processes.closed_loop``). ``make_controller`` maps a batched backend's name to its constructor.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from neuroflyer.netx.run_config import HOST_INPUT, LAVA_BACKENDS, LavaOptions

if TYPE_CHECKING:  # the command line reads the names without loading MuJoCo
    from neuroflyer.envs import Controller, EnvConfig, Episode

BATCHED_BACKENDS = ("pd", "torch", "emulator")
"""Controllers that fly many robots at once in this process (``neuroflyer.envs.fly``)."""
BACKENDS = BATCHED_BACKENDS + LAVA_BACKENDS
SDNN_BACKENDS = ("emulator", *LAVA_BACKENDS)
"""Backends that fly the netx SDNN file (the others fly the torch checkpoint or the PD law)."""

__all__ = [
    "BACKENDS",
    "BATCHED_BACKENDS",
    "LAVA_BACKENDS",
    "SDNN_BACKENDS",
    "fly_episodes",
    "make_controller",
]


def make_controller(
    backend: str,
    path: str | Path | None,
    batch: int,
    env_cfg: EnvConfig,
    steps_per_control: int | None = None,
    device: str = "cpu",
    input_path: str = HOST_INPUT,
) -> Controller:
    """A batched controller for ``batch`` robots.

    Args:
        backend: ``pd`` (``models.pd``), ``torch`` (``models.actor``) or ``emulator`` (``netx.emulator_controller``).
        path: a checkpoint (torch) or a netx file (emulator); None takes the shipped one; pd takes none.
        batch: robots flown at once.
        env_cfg: the flight's environment (the PD law reads the robot's mass, inertia and limits from it).
        steps_per_control: the emulator's K (None: the file's).
        device: the torch actor's device.
        input_path: the emulator's input path (``host``, the chip's, as the Lava backends fly by default).
    """
    from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY

    if backend == "pd":
        from neuroflyer.models.pd import PDController

        return PDController(env_cfg)
    path = Path(path) if path is not None else (DEFAULT_POLICY if backend == "torch" else DEFAULT_NET)
    if backend == "torch":
        from neuroflyer.models.actor import ActorController, load_policy

        return ActorController(load_policy(path).actor, device)
    if backend == "emulator":
        from neuroflyer.netx.emulator_controller import EmulatorController

        return EmulatorController.from_file(path, batch, steps_per_control, input_path=input_path)
    raise ValueError(f"backend {backend!r} is not batched; choose one of {', '.join(BATCHED_BACKENDS)}")


def fly_episodes(
    backend: str,
    env_cfg: EnvConfig,
    seeds: Sequence[int],
    path: str | Path | None = None,
    steps_per_control: int | None = None,
    options: LavaOptions | None = None,
) -> list[Episode]:
    """One episode per seed with any backend (``path`` and ``steps_per_control`` as ``make_controller``'s).

    ``options`` (``netx.run_config.LavaOptions``; None: the defaults) are a Lava backend's, flown on ``backend``
    (``LavaOptions.on``) by ``closed_loop.fly_lava_episodes``; the emulator takes their input path.

    Raises what ``neuroflyer.envs.fly`` or ``closed_loop.fly_lava_episodes`` raise, with the episodes flown.
    """
    options = LavaOptions() if options is None else options
    if backend in BATCHED_BACKENDS:
        from neuroflyer.envs import fly

        controller = make_controller(
            backend, path, len(seeds), env_cfg, steps_per_control, input_path=options.input_path
        )
        return fly(controller, env_cfg, list(seeds))
    from neuroflyer.processes.closed_loop import fly_lava_episodes

    return fly_lava_episodes(options.on(backend), path, env_cfg, seeds, steps_per_control=steps_per_control)
