"""The Lava closed loop of a Gymnasium task: GymEnv -> Quantize -> SDNN -> Dequantize -> GymEnv.

::

    GymEnv.obs_out -> Quantize.inp   Quantize.out -> net.inp   net.out -> Dequantize.inp
    Dequantize.out -> GymEnv.act_in

The SDNN's three processes are ``neuroflyer.processes.closed_loop.connect_sdnn``'s, with the same run options
(``netx.run_config.LavaOptions``); the timing is the file's control clock (``HostCodec.clock``,
``netx.host.ControlClock``: K Lava steps per control step after P pre-roll steps), which the environment
process asks (``neuroflyer.processes.gym_env.process.GymEnv``) as the Astrobee loop's does, so ``SdnnPolicy.act``
flying the same task in ``neuroflyer.envs.gym_env.fly_gym`` gives the same actions bit for bit. The file is
read once per flight (a ``closed_loop.Flown``; ``SdnnPolicy.flown`` passes what it holds). One run per
episode, through ``neuroflyer.lava_runtime.run_graph`` (the runtime stopped and its processes gone whatever
happens).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from neuroflyer.envs.gym_env import GymEpisode, new_gym_record, read_gym_record
from neuroflyer.lava_runtime import LavaInterrupted, LavaRunError
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import ControlClock
from neuroflyer.netx.run_config import LavaOptions, lava_options, require_backend
from neuroflyer.netx.validate import load_converted
from neuroflyer.processes.closed_loop import Flown, connect_sdnn, new_progress_file, run_episode
from neuroflyer.tempdirs import run_tempdir


@dataclass
class GymLavaGraph:
    """The four processes of one Gymnasium closed loop (and the Loihi 2 adapters, where used)."""

    env: object
    """``GymEnv``."""
    quantize: object
    """``Quantize``."""
    net: object
    """``Sdnn``."""
    dequantize: object
    """``Dequantize``."""
    clock: ControlClock
    """K Lava steps per control step after P pre-roll steps (the file's codec's, ``netx.host``)."""
    episode_length: int
    """Control steps at most."""
    adapters: list = field(default_factory=list)
    """Embedded I/O adapters between host and chip (loihi2 only)."""

    @property
    def num_steps(self) -> int:
        """Lava steps of the whole episode (the clock's)."""
        return self.clock.episode_steps(self.episode_length)


def load_gym_flown(net: str | Path | Flown) -> Flown:
    """``net`` if already read, else its file read and checked once: a netx file ``convert`` wrote, of any
    sizes (``netx.validate.load_converted``; ``NetxError`` if unusable). The task's sizes are checked against
    it by ``fly_gym_lava``."""
    if isinstance(net, Flown):
        return net
    path = Path(net)
    return Flown(path, *load_converted(path))


def build_gym_graph(
    net: str | Path | Flown,
    env_id: str,
    seed: int,
    episode_length: int,
    options: LavaOptions | str = "lava-cpu",
    *,
    env_kwargs: dict | None = None,
    record_path: str | None = None,
    progress_path: str | None = None,
    dims: tuple[int, int] | None = None,
) -> GymLavaGraph:
    """Build and connect the graph (nothing is compiled or started); ``NetxError`` if the file's sizes are
    not the task's. ``options``: the run's (a backend's name: its defaults), refused here if it cannot run;
    ``dims``: the task's (obs_dim, action_dim) where already known (None: ``task_dims``)."""
    options = lava_options(options)
    require_backend(options.backend)
    flown = load_gym_flown(net)
    _check_dims(flown, env_id, task_dims(env_id, env_kwargs) if dims is None else dims)
    from neuroflyer.processes.gym_env.process import GymEnv

    meta, codec = flown.meta, flown.meta.codec
    env = GymEnv(
        env_id=env_id,
        seed=seed,
        obs_dim=meta.obs_dim,
        action_dim=meta.action_dim,
        episode_length=episode_length,
        clock=codec.clock,
        env_kwargs=env_kwargs,
        record_path=record_path,
        progress_path=progress_path,
    )
    sdnn = connect_sdnn(flown.path, codec, options, network=flown.net)
    env.obs_out.connect(sdnn.quantize.inp)
    sdnn.dequantize.out.connect(env.act_in)
    return GymLavaGraph(
        env, sdnn.quantize, sdnn.net, sdnn.dequantize, codec.clock, int(episode_length), sdnn.adapters
    )


def fly_gym_lava(
    options: LavaOptions | str,
    net: str | Path | Flown,
    env_id: str,
    seeds: Sequence[int],
    episode_length: int,
    *,
    env_kwargs: dict | None = None,
) -> list[GymEpisode]:
    """One Lava run per seed, ``episode_length`` control steps at most; episodes with ``timing`` and ``counts``
    (the host processes' counters and the network's limit violations, replayed through the bit-exact emulator),
    as the Astrobee loop's (``closed_loop.fly_lava_episodes``).

    ``options`` are the run's (``netx.run_config.LavaOptions``; a backend's name: its defaults). ``net`` is the
    file, or one already read (``Flown``): the parent process reads it once for the whole flight.

    Raises:
        NetxError / BackendUnavailable: before anything builds (unusable options or file, sizes that are not
            the task's, loihi2 without lava-loihi), as ``fly_lava_episodes``.
        LavaRunError, LavaInterrupted: ``.episodes`` holds what was flown.
    """
    options = lava_options(options)
    require_backend(options.backend)
    flown = load_gym_flown(net)
    dims = task_dims(env_id, env_kwargs)
    _check_dims(flown, env_id, dims)
    episodes: list[GymEpisode] = []
    for seed in seeds:
        try:
            episode = _fly_one(options, flown, env_id, int(seed), int(episode_length), env_kwargs, dims)
        except (LavaRunError, LavaInterrupted) as exc:
            exc.episodes = [*episodes, *([exc.partial] if getattr(exc, "partial", None) else [])]
            raise
        episodes.append(episode)
    return episodes


def _fly_one(options, flown, env_id, seed, length, env_kwargs, dims) -> GymEpisode:
    with run_tempdir("neuroflyer-lava-") as tmp:
        record_path, progress_path = str(tmp / "record.npy"), str(tmp / "progress.npy")
        new_gym_record(record_path, length, *dims)
        new_progress_file(progress_path)
        graph = build_gym_graph(
            flown,
            env_id,
            seed,
            length,
            options,
            env_kwargs=env_kwargs,
            record_path=record_path,
            progress_path=progress_path,
            dims=dims,
        )

        def read() -> GymEpisode:
            return read_gym_record(record_path, env_id, seed)

        def stopped(partial: GymEpisode | None) -> str:
            done = 0 if partial is None else partial.length
            return f"{env_id} seed {seed}: stopped after {done} of {length} control steps"

        return run_episode(graph, options, flown, progress_path, read, stopped)


def _check_dims(flown: Flown, env_id: str, dims: tuple[int, int]) -> None:
    if (flown.meta.obs_dim, flown.meta.action_dim) != dims:
        raise NetxError(
            f"{flown.path}: its network is {flown.meta.obs_dim} -> {flown.meta.action_dim}, but {env_id} has "
            f"{dims[0]} observations and {dims[1]} actions"
        )


def task_dims(env_id: str, env_kwargs: dict | None = None) -> tuple[int, int]:
    """(obs_dim, action_dim) of ``gymnasium.make(env_id, **env_kwargs)`` (``EnvError`` for an unusable task)."""
    import gymnasium

    from neuroflyer.envs.gym_env import env_dims, make_env

    env = make_env(gymnasium.make(env_id, **(env_kwargs or {})) if env_kwargs else env_id)
    try:
        return env_dims(env)
    finally:
        env.close()
