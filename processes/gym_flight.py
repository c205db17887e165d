"""``fly(controller, env=...)``: episodes of any controller on a Gymnasium task, in this process or in Lava.

::

    fly(actor, env="Hopper-v4", seeds=[100000, 100001])                # a torch actor, lockstep in this process
    fly(policy, env="Hopper-v4", backend="lava-cpu", sdnn_model="netx") # GymEnv -> SDNN graph, one run per seed

The controller is what ``neuroflyer.processes.flight.fly`` takes: an ``SdnnPolicy`` (the bit-exact emulator,
flown from a fresh episode so the caller's is left as it was, or its netx file in Lava with ``backend``), a
torch ReLU actor (``nn.Module``, obs -> actions, clipped to [-1, 1] as ``ActorController`` clips), anything
with the controller protocol, or a plain callable. Seeds and steps are checked as the Astrobee flight checks
them (``envs.seeds.check_seeds``, 1 to ``MAX_EPISODE_LENGTH`` steps). Every flight follows
``neuroflyer.envs.gym_env``'s contract and returns its ``GymEpisode``s.
"""

from __future__ import annotations

from collections.abc import Iterable

from torch import nn

from neuroflyer.envs import EnvError
from neuroflyer.envs.gym_env import GymEpisode, env_dims, env_name, fly_gym, make_env
from neuroflyer.envs.seeds import HELD_OUT_SEED0, check_seeds
from neuroflyer.processes.backends import LAVA_BACKENDS
from neuroflyer.processes.flight import checked_steps, in_process
from neuroflyer.processes.policy import SdnnPolicy

IN_PROCESS = {None: None, "torch": nn.Module, "emulator": SdnnPolicy}
"""The backends that fly a Gymnasium task in this process, and the controller each flies (None: any)."""
DEFAULT_MAX_STEPS = 1000
"""Control steps of a task whose spec gives no ``max_episode_steps``."""


def fly_env(
    controller,
    env,
    seeds: Iterable[int] = (HELD_OUT_SEED0,),
    *,
    backend: str | None = None,
    steps: int | None = None,
    sdnn_model: str | None = None,
    **conditions,
) -> list[GymEpisode]:
    """One episode per seed of the Gymnasium task ``env`` (an id, or an instance for one seed in this process).

    Args:
        controller: who computes the actions (see the module docstring).
        env: a Gymnasium id (``Hopper-v4``) or a ``gymnasium.Env``; with a Lava backend, an id or an instance
            made by ``gymnasium.make`` (its spec is rebuilt inside the environment process).
        seeds: ``reset`` seeds, one episode each, integers from 0 to 2**32 - 1. The default is the Astrobee
            flight's, the first held-out seed (``envs.seeds.HELD_OUT_SEED0``): ``train --env`` resets its N
            environments with seeds ``seed .. seed + N - 1`` first, so the low seeds are where training began.
        backend: None, ``torch`` (an ``nn.Module``) or ``emulator`` (an ``SdnnPolicy``) fly in this process;
            ``lava-cpu`` or ``loihi2`` flies an ``SdnnPolicy``'s file as the Gymnasium closed loop
            (``neuroflyer.processes.gym_loop``), with the policy's run options (``SdnnPolicy.lava_options``).
        steps: control steps at most, 1 to ``MAX_EPISODE_LENGTH`` (default: the task's ``max_episode_steps``).
        sdnn_model: a Lava backend's SDNN process model (``netx.run_config.SDNN_MODELS``; None: the backend's
            own).
        conditions: none are taken (Astrobee's flight conditions); given, they are refused.

    Raises:
        EnvError: seeds or steps that are not what is written above, an unknown or Astrobee-only backend, a
            controller the backend does not fly, flight conditions, ``sdnn_model`` without a Lava backend, an
            unknown id, or a network whose sizes are not the task's. ``NetxError``: Lava options that cannot run.
    """
    seeds = check_seeds(seeds)
    steps = checked_steps(steps)
    controller = _checked_controller(controller, backend)
    if conditions:
        raise EnvError(
            f"fly(env=...): {', '.join(sorted(conditions))}: Astrobee flight conditions; a Gymnasium task "
            "takes none"
        )
    if backend in IN_PROCESS:
        if sdnn_model is not None:
            raise EnvError(f"sdnn_model: Lava options need backend={' or '.join(map(repr, LAVA_BACKENDS))}")
        if isinstance(controller, SdnnPolicy):
            _check_sizes(controller, env)
        return fly_gym(in_process(controller), env, seeds, steps)
    options = controller.lava_options(backend, sdnn_model=sdnn_model)  # NetxError before any env is made
    _check_sizes(controller, env)
    env_id, kwargs = _spec_of(env)
    from neuroflyer.processes.gym_loop import fly_gym_lava

    # The policy's options and what it read: the file is not read again.
    length = steps or _max_steps(env)
    return fly_gym_lava(options, controller.flown(), env_id, seeds, length, env_kwargs=kwargs)


def _checked_controller(controller, backend: str | None):
    if backend not in IN_PROCESS and backend not in LAVA_BACKENDS:
        names = ", ".join(str(b) for b in IN_PROCESS)
        raise EnvError(
            f"backend {backend!r}: a Gymnasium task flies in this process ({names}) or in {', '.join(LAVA_BACKENDS)}"
        )
    if controller is None:
        raise EnvError("fly(env=...) needs a controller: a Gymnasium task has no shipped one")
    if not callable(controller):
        raise EnvError(
            f"fly needs a controller that maps observations to actions, not a {type(controller).__name__}"
        )
    kind = IN_PROCESS.get(backend, SdnnPolicy)
    if kind is not None and not isinstance(controller, kind):
        what = "an SdnnPolicy's netx file" if backend in LAVA_BACKENDS else f"a {kind.__name__}"
        raise EnvError(f"backend {backend!r} flies {what}, not a {type(controller).__name__}")
    return controller


def _check_sizes(policy: SdnnPolicy, env) -> None:
    made = make_env(env)
    try:
        dims = env_dims(made)
    finally:
        if isinstance(env, str):
            made.close()
    if (policy.obs_dim, policy.action_dim) != dims:
        raise EnvError(
            f"{policy.path}: its network is {policy.obs_dim} -> {policy.action_dim}, but {env_name(made)} has "
            f"{dims[0]} observations and {dims[1]} actions"
        )


def _spec_of(env) -> tuple[str, dict]:
    """The id and ``make`` keyword arguments a Lava environment process rebuilds ``env`` from."""
    if isinstance(env, str):
        return env, {}
    spec = getattr(env, "spec", None)
    if spec is None:
        raise EnvError(
            f"a {type(env).__name__} without a Gymnasium spec cannot be rebuilt in a Lava process; give its id"
        )
    return spec.id, dict(spec.kwargs or {})


def _max_steps(env) -> int:
    made = make_env(env)
    spec = getattr(made, "spec", None)
    if isinstance(env, str):
        made.close()
    return int(spec.max_episode_steps) if spec is not None and spec.max_episode_steps else DEFAULT_MAX_STEPS
