"""``fly``: episodes of any controller on an Astrobee task, in this process or as a Lava process graph.

::

    fly(controller, task="undock")                                       # batched MuJoCo, every robot at once
    fly(policy, task="undock", seeds=[100000], backend="lava-cpu")       # the Lava closed loop, one per seed
    fly(backend="pd", seeds=range(100000, 100010))                       # the command line's backends by name
    fly(policy, env="Hopper-v4", seeds=[0], steps=1000)                  # a Gymnasium task (processes.gym_flight)

The controller is an ``SdnnPolicy`` (the SDNN, through the bit-exact emulator, or in Lava with ``backend``), a
torch ReLU actor (``nn.Module``, obs -> actions), anything with the controller protocol
(``neuroflyer.envs.controller``), or a plain callable obs -> actions. Every flight follows the one episode
contract (``neuroflyer.envs.episode``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import numpy as np
from torch import nn

from neuroflyer.envs import EnvConfig, EnvError, Episode, eval_env_config
from neuroflyer.envs import fly as fly_batched
from neuroflyer.envs.config import MAX_EPISODE_LENGTH, TASKS
from neuroflyer.envs.seeds import HELD_OUT_SEED0, check_seeds
from neuroflyer.processes.backends import BACKENDS, BATCHED_BACKENDS, LAVA_BACKENDS
from neuroflyer.processes.policy import SdnnPolicy

NOT_CONDITIONS = ("task", "episode_length", "auto_reset", "randomization")
"""``EnvConfig`` fields that ``fly`` sets itself (``task``, ``steps``) or that an evaluation fixes."""


def fly(
    controller=None,
    task: str = "undock",
    seeds: Iterable[int] = (HELD_OUT_SEED0,),
    *,
    backend: str | None = None,
    steps: int | None = None,
    sdnn_model: str | None = None,
    env=None,
    **conditions,
) -> list[Episode]:
    """One episode per seed; the seed fixes the goal (and any noise) on every machine.

    Args:
        controller: who computes the actions (see the module docstring); None with a ``backend`` flies that
            backend's shipped controller, as the command line does (the PD law of this flight, the shipped
            actor, the shipped SDNN). An ``SdnnPolicy`` is flown from a fresh episode and left as it was.
        task: ``undock`` or ``random``.
        seeds: episode seeds, integers from 0 to 2**32 - 1; held-out goals start at 100000 (the default,
            ``neuroflyer.envs.seeds.HELD_OUT_SEED0``).
        backend: the command line's names. None flies any controller in this process, and so do ``pd`` (a
            ``PDController``), ``torch`` (an ``nn.Module``) and ``emulator`` (an ``SdnnPolicy``); ``lava-cpu`` or
            ``loihi2`` flies an ``SdnnPolicy``'s file as the Lava closed loop (``neuroflyer.processes.closed_loop``).
        steps: control steps per episode, 1 to ``MAX_EPISODE_LENGTH`` (default: the full 200, 20 s).
        sdnn_model: a Lava backend's SDNN process model (``netx.run_config.SDNN_MODELS``; None: the backend's
            own); the rest of the run's options are the policy's (``SdnnPolicy.lava_options``).
        env: a Gymnasium id or ``gymnasium.Env`` to fly instead of Astrobee; then ``task`` is unused,
            ``conditions`` are refused, and the episodes are ``GymEpisode``s
            (``neuroflyer.processes.gym_flight.fly_env``, which checks seeds, steps and backends alike).
        conditions: ``EnvConfig`` fields of the flight (``action_delay``, ``mass_scale``, ...).

    Raises:
        EnvError: an unknown task, backend or condition, seeds or steps that are not what is written above, or
            a controller the backend does not fly; ``ConfigError``: a condition that cannot be flown. What the
            flight itself raises carries the episodes flown (``episodes``), a wrong action shape included.
    """
    if env is not None:
        from neuroflyer.processes.gym_flight import fly_env

        return fly_env(
            controller, env, seeds, backend=backend, steps=steps, sdnn_model=sdnn_model, **conditions
        )
    if task not in TASKS:
        raise EnvError(f"task {task!r} is unknown; choose one of {', '.join(TASKS)}")
    if backend is not None and backend not in BACKENDS:
        raise EnvError(
            f"backend {backend!r}: fly flies in this process (None, {', '.join(BATCHED_BACKENDS)}) or in "
            f"{', '.join(LAVA_BACKENDS)}"
        )
    seeds = check_seeds(seeds)
    env_cfg = eval_env_config(task, episode_length=checked_steps(steps), **_checked_conditions(conditions))
    controller = _controller_of(controller, backend, env_cfg)
    if isinstance(controller, SdnnPolicy):
        controller.check_environment()
    if backend not in LAVA_BACKENDS:
        return fly_batched(in_process(controller), env_cfg, seeds)
    from neuroflyer.processes.closed_loop import fly_lava_episodes

    # The policy's options (its SigmaDelta model and input path) and what it read: the file is not read again.
    options = controller.lava_options(backend, sdnn_model=sdnn_model)
    return fly_lava_episodes(options, controller.flown(), env_cfg, seeds)


def checked_steps(steps) -> int | None:
    """``fly``'s ``steps``: None (the task's length) or a whole number from 1 to ``MAX_EPISODE_LENGTH``;
    ``EnvError`` else. Shared by the Astrobee and the Gymnasium flights."""
    if steps is None:
        return None
    whole = isinstance(steps, int | np.integer) and not isinstance(steps, bool)
    if not whole or not 1 <= steps <= MAX_EPISODE_LENGTH:  # checked before the record is allocated
        raise EnvError(f"steps must be a whole number from 1 to {MAX_EPISODE_LENGTH}, got {steps!r}")
    return int(steps)


def _checked_conditions(conditions: dict) -> dict:
    allowed = [f.name for f in dataclasses.fields(EnvConfig) if f.name not in NOT_CONDITIONS]
    for name in conditions:
        if name == "episode_length":
            raise EnvError("fly sets the episode's length with steps=, not episode_length=")
        if name not in allowed:
            raise EnvError(f"fly: {name!r} is no flight condition; the conditions are {', '.join(allowed)}")
    return conditions


def _controller_of(controller, backend: str | None, env_cfg: EnvConfig):
    """The controller to fly: the caller's, checked against what ``backend`` flies, or the backend's shipped one."""
    from neuroflyer.models.pd import PDController

    kinds = {"pd": PDController, "torch": nn.Module, "emulator": SdnnPolicy}
    kind = kinds.get(backend, SdnnPolicy if backend in LAVA_BACKENDS else None)
    if controller is None:
        if backend is None:
            raise EnvError("fly needs a controller, or a backend whose shipped controller it flies")
        if backend == "pd":
            return PDController(env_cfg)
        if backend == "torch":
            from neuroflyer.models.actor import load_actor

            return load_actor()
        return SdnnPolicy.load()
    if not callable(controller):
        raise EnvError(
            f"fly needs a controller that maps observations to actions, not a {type(controller).__name__}"
        )
    if kind is not None and not isinstance(controller, kind):
        raise EnvError(f"backend {backend!r} flies a {kind.__name__}, not a {type(controller).__name__}")
    return controller


def in_process(controller):
    """What flies in this process for ``controller``: a fresh episode of an ``SdnnPolicy`` (the caller's is
    left where it was), an ``ActorController`` for a torch module, any other callable as it is."""
    if isinstance(controller, SdnnPolicy):
        return controller.fresh()  # the caller's episode stays where it was
    if isinstance(controller, nn.Module):
        from neuroflyer.models.actor import ActorController

        return ActorController(controller)
    return controller
