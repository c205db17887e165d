"""``fly``: episodes of any controller on an Astrobee task, in this process or as a Lava process graph.

::

    fly(controller, task="undock", seeds=[100000])                      # batched MuJoCo, every robot at once
    fly(policy, task="undock", seeds=[100000], backend="lava-cpu")      # the Lava closed loop, one per seed

The controller is an ``SdnnPolicy`` (the SDNN, through the bit-exact emulator, or in Lava with ``backend``), a
torch ReLU actor (``nn.Module``, obs -> actions), anything with the controller protocol
(``neuroflyer.envs.controller``), or a plain callable obs -> actions. Every flight follows the one episode
contract (``neuroflyer.envs.episode``).
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn

from neuroflyer.envs import EnvError, Episode, eval_env_config
from neuroflyer.envs import fly as fly_batched
from neuroflyer.envs.config import TASKS
from neuroflyer.processes.backends import LAVA_BACKENDS
from neuroflyer.processes.policy import SdnnPolicy


def fly(
    controller,
    task: str = "undock",
    seeds: Sequence[int] = (0,),
    *,
    backend: str | None = None,
    steps: int | None = None,
    sdnn_model: str | None = None,
    **conditions,
) -> list[Episode]:
    """One episode per seed; the seed fixes the goal (and any noise) on every machine.

    Args:
        controller: who computes the actions (see the module docstring).
        task: ``undock`` or ``random``.
        seeds: episode seeds; held-out goals start at 100000.
        backend: None flies in this process; ``lava-cpu`` or ``loihi2`` flies an ``SdnnPolicy``'s file as the
            Lava closed loop (``neuroflyer.processes.closed_loop``).
        steps: control steps per episode (default: the full 200, 20 s).
        sdnn_model: the SDNN process's model on a Lava backend (``netx.run_config.SDNN_MODELS``: ``netx``, lava-dl's
            own blocks, or ``one-process``; None: the backend's default).
        conditions: ``EnvConfig`` fields of the flight (``action_delay``, ``mass_scale``, ...).

    Raises:
        EnvError: an unknown task, an empty seed list, or a Lava backend for something that is not an
            ``SdnnPolicy``; what the flight itself raises carries the episodes flown (``episodes``).
    """
    if task not in TASKS:
        raise EnvError(f"task {task!r} is unknown; choose one of {', '.join(TASKS)}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise EnvError("fly needs at least one seed")
    env_cfg = eval_env_config(task, episode_length=steps, **conditions)
    if isinstance(controller, SdnnPolicy):
        controller.check_environment()
    if backend is None:
        return fly_batched(_controller(controller), env_cfg, seeds)
    if backend not in LAVA_BACKENDS:
        raise EnvError(
            f"backend {backend!r}: fly flies in this process (None) or in {', '.join(LAVA_BACKENDS)}"
        )
    if not isinstance(controller, SdnnPolicy):
        raise EnvError(
            f"backend {backend!r} flies an SdnnPolicy's netx file, not a {type(controller).__name__}"
        )
    from neuroflyer.processes.closed_loop import fly_lava_episodes

    return fly_lava_episodes(
        backend, controller.path, env_cfg, seeds, sigma_delta=controller.sigma_delta, sdnn_model=sdnn_model
    )


def _controller(controller):
    if isinstance(controller, nn.Module):
        from neuroflyer.models.actor import ActorController

        return ActorController(controller)
    return controller
