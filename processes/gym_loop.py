"""The Lava closed loop of a Gymnasium task: GymEnv -> Quantize -> SDNN -> Dequantize -> GymEnv.

::

    GymEnv.obs_out -> Quantize.inp   Quantize.out -> net.inp   net.out -> Dequantize.inp
    Dequantize.out -> GymEnv.act_in

The SDNN's three processes are ``neuroflyer.processes.closed_loop.connect_sdnn``'s, with the same input paths
and SDNN models; the timing (K Lava steps per control step, the pre-roll) is the environment process's
(``neuroflyer.processes.gym_env.process.GymEnv``), the Astrobee loop's, so ``SdnnPolicy.act`` flying the same
task in ``neuroflyer.envs.gym_env.fly_gym`` gives the same actions bit for bit. One run per episode, through
``neuroflyer.lava_runtime.run_graph`` (the runtime stopped and its processes gone whatever happens).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from neuroflyer.envs.gym_env import GymEpisode, new_gym_record, read_gym_record
from neuroflyer.lava_runtime import STALL_TIMEOUT_S, LavaInterrupted, LavaRunError, run_graph
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.run_config import (
    HOST_INPUT,
    check_input_path,
    check_sdnn_model,
    default_sdnn_model,
    loihi2_config,
    require_backend,
    sim_config,
)
from neuroflyer.netx.sigma_delta import CHIP, DEFAULT_MODEL, check_model
from neuroflyer.netx.validate import load_converted
from neuroflyer.processes.closed_loop import (
    connect_sdnn,
    new_progress_file,
    read_counts,
    read_progress,
)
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
    adapters: list
    """Embedded I/O adapters between host and chip (loihi2 only)."""
    steps_per_control: int
    """K, Lava steps per control step."""
    preroll_steps: int
    """Lava steps before the first control step."""
    episode_length: int
    """Control steps at most."""

    @property
    def num_steps(self) -> int:
        """Lava steps of the whole episode."""
        return self.preroll_steps + self.steps_per_control * self.episode_length


def build_gym_graph(
    net_path: str | Path,
    env_id: str,
    seed: int,
    episode_length: int,
    *,
    env_kwargs: dict | None = None,
    backend: str = "lava-cpu",
    input_path: str = HOST_INPUT,
    sigma_delta: str = DEFAULT_MODEL,
    record_path: str | None = None,
    progress_path: str | None = None,
) -> GymLavaGraph:
    """Build and connect the graph (nothing is compiled or started); ``NetxError`` if the file's sizes are
    not the task's."""
    require_backend(backend)
    check_input_path(backend, input_path)
    path = Path(net_path)
    meta = load_converted(path)[1]
    obs_dim, action_dim = _task_dims(env_id, env_kwargs)
    if (meta.obs_dim, meta.action_dim) != (obs_dim, action_dim):
        raise NetxError(
            f"{path}: its network is {meta.obs_dim} -> {meta.action_dim}, but {env_id} has {obs_dim} "
            f"observations and {action_dim} actions"
        )
    from neuroflyer.processes.gym_env.process import GymEnv

    codec = meta.codec
    env = GymEnv(
        env_id=env_id,
        seed=seed,
        obs_dim=obs_dim,
        action_dim=action_dim,
        episode_length=episode_length,
        steps_per_control=codec.steps_per_control,
        preroll_steps=codec.preroll_steps,
        env_kwargs=env_kwargs,
        record_path=record_path,
        progress_path=progress_path,
    )
    sdnn = connect_sdnn(path, codec, backend=backend, input_path=input_path, sigma_delta=sigma_delta)
    env.obs_out.connect(sdnn.quantize.inp)
    sdnn.dequantize.out.connect(env.act_in)
    return GymLavaGraph(
        env,
        sdnn.quantize,
        sdnn.net,
        sdnn.dequantize,
        sdnn.adapters,
        codec.steps_per_control,
        codec.preroll_steps,
        int(episode_length),
    )


def fly_gym_lava(
    backend: str,
    net_path: str | Path,
    env_id: str,
    seeds: Sequence[int],
    episode_length: int,
    *,
    env_kwargs: dict | None = None,
    input_path: str = HOST_INPUT,
    sigma_delta: str = DEFAULT_MODEL,
    sdnn_model: str | None = None,
    stall_s: float | None = STALL_TIMEOUT_S,
) -> list[GymEpisode]:
    """One Lava run per seed; episodes with ``timing`` and ``counts`` (the host processes' counters and the
    network's limit violations, replayed through the bit-exact emulator), as the Astrobee loop's.

    Raises:
        NetxError / ValueError / BackendUnavailable: before anything builds, as ``fly_lava_episodes``.
        LavaRunError, LavaInterrupted: ``.episodes`` holds what was flown.
    """
    require_backend(backend)
    check_model(sigma_delta)
    check_input_path(backend, input_path)
    sdnn_model = check_sdnn_model(backend, sdnn_model or default_sdnn_model(backend))
    if backend == "loihi2" and sigma_delta != CHIP:
        raise NetxError(f"--sigma-delta {sigma_delta} is a CPU model; Loihi 2 runs its own arithmetic")
    path = Path(net_path)
    load_converted(path)  # a file convert wrote, of any sizes (the task's are checked as the graph builds)
    episodes: list[GymEpisode] = []
    for seed in seeds:
        try:
            episodes.append(
                _fly_one(
                    backend,
                    path,
                    env_id,
                    int(seed),
                    episode_length,
                    env_kwargs,
                    input_path,
                    sigma_delta,
                    sdnn_model,
                    stall_s,
                )
            )
        except (LavaRunError, LavaInterrupted) as exc:
            exc.episodes = [*episodes, *([exc.partial] if getattr(exc, "partial", None) else [])]
            raise
    return episodes


def _fly_one(backend, path, env_id, seed, length, env_kwargs, input_path, sigma_delta, sdnn_model, stall_s):
    obs_dim, action_dim = _task_dims(env_id, env_kwargs)
    with run_tempdir("neuroflyer-lava-") as tmp:
        record_path, progress_path = str(tmp / "record.npy"), str(tmp / "progress.npy")
        new_gym_record(record_path, length, obs_dim, action_dim)
        new_progress_file(progress_path)
        graph = build_gym_graph(
            path,
            env_id,
            seed,
            length,
            env_kwargs=env_kwargs,
            backend=backend,
            input_path=input_path,
            sigma_delta=sigma_delta,
            record_path=record_path,
            progress_path=progress_path,
        )
        profilers = None
        if backend == "loihi2":
            run_cfg, profilers = loihi2_config(graph.num_steps)
        else:
            run_cfg = sim_config(sigma_delta, sdnn_model=sdnn_model)
        try:
            counts, timing = run_graph(
                graph.env,
                run_cfg,
                graph.num_steps,
                lambda: read_counts(graph),
                progress=lambda: read_progress(progress_path),
                stall_s=stall_s,
            )
        except (LavaRunError, LavaInterrupted) as exc:
            exc.partial = read_gym_record(record_path, env_id, seed)
            raise
        episode = read_gym_record(record_path, env_id, seed)
    episode.counts = {**counts, **replay_counts(path, episode.observations, sigma_delta, input_path)}
    episode.timing = {
        **timing,
        "sigma_delta_model": sigma_delta,
        "input_path": input_path,
        "sdnn_model": sdnn_model,
        "steps_per_control": graph.steps_per_control,
        **(profilers.summary() if profilers is not None else {}),
    }
    return episode


def replay_counts(path: Path, observations, sigma_delta: str, input_path: str) -> dict:
    """The emulator's counts of an episode flown in Lava, its observations fed again (the two are bit-exact):
    the limit violations of the network inside that run, hidden layers included, which no host process sees."""
    from neuroflyer.netx.emulator_controller import EmulatorController

    net, meta = load_converted(path)
    controller = EmulatorController.of_network(path, net, meta, 1, sigma_delta, input_path)
    for obs in observations:
        controller(obs[None])
    return controller.episode_counts()[0]


def _task_dims(env_id: str, env_kwargs: dict | None) -> tuple[int, int]:
    import gymnasium

    from neuroflyer.envs.gym_env import env_dims, make_env

    env = make_env(gymnasium.make(env_id, **(env_kwargs or {})) if env_kwargs else env_id)
    try:
        return env_dims(env)
    finally:
        env.close()
