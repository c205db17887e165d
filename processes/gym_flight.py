"""``fly(controller, env=...)``: episodes of any controller on a Gymnasium task, in this process or in Lava.

::

    fly(actor, env="Hopper-v4", seeds=[0, 1])                          # a torch actor, lockstep in this process
    fly(policy, env="Hopper-v4", seeds=[0], backend="lava-cpu")        # GymEnv -> SDNN graph, one run per seed

The controller is what ``neuroflyer.processes.flight.fly`` takes: an ``SdnnPolicy`` (the bit-exact emulator, or
its netx file in Lava with ``backend``), a torch ReLU actor (``nn.Module``, obs -> actions, clipped to
[-1, 1] as ``ActorController`` clips), anything with the controller protocol, or a plain callable. Every
flight follows ``neuroflyer.envs.gym_env``'s contract and returns its ``GymEpisode``s.
"""

from __future__ import annotations

from collections.abc import Sequence

from neuroflyer.envs import EnvError
from neuroflyer.envs.gym_env import GymEpisode, env_dims, env_name, fly_gym, make_env
from neuroflyer.processes.backends import LAVA_BACKENDS
from neuroflyer.processes.policy import SdnnPolicy


def fly_env(
    controller,
    env,
    seeds: Sequence[int] = (0,),
    *,
    backend: str | None = None,
    steps: int | None = None,
    **lava_options,
) -> list[GymEpisode]:
    """One episode per seed of the Gymnasium task ``env`` (an id, or an instance for one seed in this process).

    Args:
        controller: who computes the actions (see the module docstring).
        env: a Gymnasium id (``Hopper-v4``) or a ``gymnasium.Env``; with a Lava backend, an id or an instance
            made by ``gymnasium.make`` (its spec is rebuilt inside the environment process).
        seeds: ``reset`` seeds, one episode each.
        backend: None flies in this process; ``lava-cpu`` or ``loihi2`` flies an ``SdnnPolicy``'s file as the
            Gymnasium closed loop (``neuroflyer.processes.gym_loop``).
        steps: control steps at most (default: the task's ``max_episode_steps``).
        lava_options: ``fly_gym_lava``'s ``sdnn_model``, ``input_path``, ``stall_s`` (Lava backends only).

    Raises:
        EnvError: an unknown id, an empty seed list, a network whose sizes are not the task's, Lava options
            without a Lava backend, or a Lava backend for something that is not an ``SdnnPolicy``.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise EnvError("fly needs at least one seed")
    if steps is not None and (isinstance(steps, bool) or int(steps) != steps or steps < 1):
        raise EnvError(f"steps must be a whole number >= 1, got {steps!r}")
    if isinstance(controller, SdnnPolicy):
        _check_sizes(controller, env)
    if backend is None:
        if lava_options:
            raise EnvError(
                f"{', '.join(sorted(lava_options))}: Lava options need backend='lava-cpu' or 'loihi2'"
            )
        from neuroflyer.processes.flight import _controller

        return fly_gym(_controller(controller), env, seeds, steps)
    if backend not in LAVA_BACKENDS:
        raise EnvError(
            f"backend {backend!r}: fly flies in this process (None) or in {', '.join(LAVA_BACKENDS)}"
        )
    if not isinstance(controller, SdnnPolicy):
        raise EnvError(
            f"backend {backend!r} flies an SdnnPolicy's netx file, not a {type(controller).__name__}"
        )
    env_id, kwargs = _spec_of(env)
    length = int(steps or _max_steps(env))
    from neuroflyer.processes.gym_loop import fly_gym_lava

    options = {"input_path": controller.input_path, "sigma_delta": controller.sigma_delta, **lava_options}
    return fly_gym_lava(backend, controller.path, env_id, seeds, length, env_kwargs=kwargs, **options)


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
    return int(spec.max_episode_steps) if spec is not None and spec.max_episode_steps else 1000
