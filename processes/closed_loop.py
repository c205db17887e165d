"""The Lava closed loop: environment -> quantize -> SDNN -> dequantize -> environment, on the CPU or Loihi 2.

::

    MujocoEnv.obs_out -> Quantize.inp   Quantize.out -> net.inp                          (lava-cpu)
                                        Quantize.out -> PyToNxAdapter -> net.inp         (loihi2)
    net (Sdnn): its first Dense (host input), or the Input block's Delta neuron (lava-cpu, netx input)
    net.out -> Dequantize.inp  (loihi2: net.out -> NxToPyAdapter -> Dequantize.inp)
    Dequantize.out -> MujocoEnv.act_in

By default every backend flies the chip's graph: the quantize process runs the Input block's Delta encoder on
the host (16-bit messages, the remainder carried; ``netx.run_config.HOST_INPUT``) and netx skips its Input
block, so ``lava-cpu``, ``loihi2`` and the emulator take one input path. ``input_path="netx"`` keeps the
in-graph Delta neuron of netx's Input block on the CPU (unbounded int32 messages) as a named alternative.

The SDNN is one process, ``neuroflyer.processes.sdnn.process.Sdnn``, built from the netx file: on the CPU by
default its one-process model runs the whole network (``--sdnn-model one-process``), else it expands into
lava-dl's ``netx.hdf5.Network`` (``netx``, the reference, and always on Loihi 2;
``neuroflyer.netx.run_config.SDNN_MODELS``). Timing is the environment process's
(``neuroflyer.processes.mujoco_env.process.MujocoEnv``): K = ``steps_per_control`` Lava steps per control step
with the observation held, the last step's output applied, the network's state kept across control steps; the
emulator's ``act`` follows the same contract, which is why the two closed loops agree bit for bit.

Reliability: every run goes through ``neuroflyer.lava_runtime.run_graph``, so it ends with the runtime stopped
and no forked model process left behind, whatever happened. A failure in a model process is raised as
``LavaRunError`` carrying the original exception's type and message and the part of the episode flown until then.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuroflyer.envs import EnvConfig
from neuroflyer.envs.episode import Episode, new_record_file, read_record
from neuroflyer.lava_runtime import STALL_TIMEOUT_S, LavaInterrupted, LavaRunError, run_graph
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import load_network
from neuroflyer.netx.run_config import (
    HOST_INPUT,
    ONE_PROCESS,
    check_input_path,
    check_sdnn_model,
    default_sdnn_model,
    loihi2_config,
    require_backend,
    sim_config,
)
from neuroflyer.netx.sigma_delta import CHIP, DEFAULT_MODEL, check_model
from neuroflyer.netx.validate import load_actor
from neuroflyer.tempdirs import run_tempdir


@dataclass
class LavaGraph:
    """The four processes of one closed loop (and the Loihi 2 adapters, where used)."""

    env: object
    """``MujocoEnv``."""
    quantize: object
    """``Quantize``."""
    net: object
    """``Sdnn`` (``neuroflyer.processes.sdnn``)."""
    dequantize: object
    """``Dequantize``."""
    meta: SdnnMetadata
    """The netx file's metadata."""
    steps_per_control: int
    """K, Lava steps per control step."""
    adapters: list = field(default_factory=list)
    """Embedded I/O adapters between host and chip (loihi2 only)."""
    preroll_steps: int = 0
    """Lava steps before the first control step (``netx.host``)."""

    @property
    def episode_length(self) -> int:
        return self.env.env_cfg.episode_length

    @property
    def num_steps(self) -> int:
        """Lava steps of the whole episode."""
        return self.preroll_steps + self.steps_per_control * self.episode_length


def load_checked(net_path: str | Path | None) -> tuple[Path, SdnnMetadata]:
    """Validate a netx file for the closed loop before any Lava process exists (``NetxError`` if unusable).

    The check is ``neuroflyer.netx.validate.load_actor``, the one every backend and ``verify`` use.
    """
    path = path_of(net_path)
    return path, load_actor(path)[1]


def path_of(net_path: str | Path | None) -> Path:
    """The netx file a closed loop flies: ``net_path``, or the shipped SDNN."""
    from neuroflyer.models.shipped import DEFAULT_NET

    return Path(net_path) if net_path is not None else DEFAULT_NET


def build_graph(
    net_path: str | Path | None,
    env_cfg: EnvConfig,
    seed: int,
    *,
    backend: str = "lava-cpu",
    steps_per_control: int | None = None,
    input_path: str = HOST_INPUT,
    record_path: str | None = None,
    progress_path: str | None = None,
    sigma_delta: str = DEFAULT_MODEL,
) -> LavaGraph:
    """Build and connect the closed-loop graph (nothing is compiled or started).

    Args:
        net_path: netx file with the project's metadata; None means the shipped ``DEFAULT_NET``.
        env_cfg: environment settings (task, episode length, dynamics scales, ...).
        seed: episode seed.
        backend: ``lava-cpu`` or ``loihi2`` (refused here when lava-loihi is missing).
        steps_per_control: K; None takes the file's ``steps_per_control``. 1 is the pipelined mode.
        input_path: ``host`` (default; the chip's graph): the quantize process Delta-encodes with 16-bit
            messages and netx's Input block is skipped; ``netx`` (CPU only): quantized integers into the Input
            block's Delta neuron (``netx.run_config.INPUT_PATHS``).
        record_path: passed to ``MujocoEnv`` (the per-step record that survives a failure).
        progress_path: passed to ``MujocoEnv`` (the Lava step it completed last, for the runner's watchdog).
        sigma_delta: the SigmaDelta model of the SDNN's one-process model (``connect_sdnn``).
    """
    require_backend(backend)
    check_input_path(backend, input_path)
    path, meta = load_checked(net_path)
    from neuroflyer.processes.mujoco_env.process import MujocoEnv

    codec = meta.codec.replace(steps_per_control=int(steps_per_control or meta.codec.steps_per_control))
    k = codec.steps_per_control
    preroll = codec.preroll_steps
    env = MujocoEnv(
        seed=seed,
        steps_per_control=k,
        env_cfg=env_cfg,
        record_path=record_path,
        progress_path=progress_path,
        preroll_steps=preroll,
    )
    sdnn = connect_sdnn(path, codec, backend=backend, input_path=input_path, sigma_delta=sigma_delta)
    env.obs_out.connect(sdnn.quantize.inp)
    sdnn.dequantize.out.connect(env.act_in)
    return LavaGraph(env, sdnn.quantize, sdnn.net, sdnn.dequantize, meta, k, sdnn.adapters, preroll)


@dataclass
class SdnnChain:
    """Quantize -> the SDNN process -> Dequantize, connected; ``quantize.inp`` and ``dequantize.out`` are free."""

    quantize: object
    """``Quantize``: float observations in (``inp``)."""
    net: object
    """``Sdnn`` (``neuroflyer.processes.sdnn``): its model is the run configuration's choice."""
    dequantize: object
    """``Dequantize``: float actions out (``out``)."""
    adapters: list = field(default_factory=list)
    """Embedded I/O adapters between host and chip (loihi2 only)."""


def connect_sdnn(
    path: Path,
    codec,
    *,
    backend: str = "lava-cpu",
    input_path: str = HOST_INPUT,
    sigma_delta: str = DEFAULT_MODEL,
) -> SdnnChain:
    """Build the SDNN's three processes from a checked netx file and its host codec, and connect them.

    ``input_path`` ``host`` (the chip's graph, the default) runs the Input layer's Delta encoding in the
    quantize process, with 16-bit messages, and skips netx's Input block; ``netx`` (CPU only) feeds the
    quantized observation into the Input block. On Loihi 2 the embedded I/O adapters sit between host and chip,
    and the output's unsigned 24-bit words are sign-extended by the dequantize process. ``sigma_delta`` is the
    SigmaDelta model of the SDNN's one-process model (``Sdnn``); which of its models runs is the run
    configuration's choice (``netx.run_config.sim_config``'s ``sdnn_model``, ``loihi2_config``).
    """
    from neuroflyer.processes.dequantize.process import Dequantize
    from neuroflyer.processes.quantize.process import Quantize
    from neuroflyer.processes.sdnn.process import Sdnn

    on_chip = backend == "loihi2"
    host_delta = check_input_path(backend, input_path) == HOST_INPUT
    network = load_network(path)
    quantize = Quantize(
        codec=codec, shape=(network.n_in,), delta_encode=host_delta, vth=network.layers[0].vth
    )
    dequantize = Dequantize(codec=codec, sign_extend=on_chip)
    # skip_layers=1 drops the Input block; the first Dense then takes the host's 16-bit graded messages.
    net = Sdnn(net_config=path, skip_layers=1 if host_delta else 0, sigma_delta=sigma_delta)
    adapters = []
    if on_chip:
        from lava.proc.embedded_io import spike

        to_chip = spike.PyToNxAdapter(shape=net.inp.shape, num_message_bits=16)
        from_chip = spike.NxToPyAdapter(shape=net.out.shape, num_message_bits=24)
        quantize.out.connect(to_chip.inp)
        to_chip.out.connect(net.inp)
        net.out.connect(from_chip.inp)
        from_chip.out.connect(dequantize.inp)
        adapters = [to_chip, from_chip]
    else:
        quantize.out.connect(net.inp)
        net.out.connect(dequantize.inp)
    return SdnnChain(quantize, net, dequantize, adapters)


def fly_lava_episodes(
    backend: str,
    net_path: str | Path | None,
    env_cfg: EnvConfig,
    seeds: Sequence[int],
    progress: Callable[[str], None] | None = None,
    steps_per_control: int | None = None,
    input_path: str = HOST_INPUT,
    sigma_delta: str = DEFAULT_MODEL,
    stall_s: float | None = STALL_TIMEOUT_S,
    sdnn_model: str | None = None,
) -> list[Episode]:
    """Fly one episode per seed in Lava, ``env_cfg.episode_length`` control steps each, a fresh network each.

    Each episode is one ``run(RunSteps(K * episode_length))`` call. The returned episodes carry ``timing``
    (compile, start-up and run seconds, wall ms per Lava step, profiler figures on Loihi 2, the SigmaDelta
    model) and ``counts``: saturated observation and action entries, 24-bit overflows of the output, input
    messages the host Delta encoder saturated at 16 bits, ``sigma_delta_model``, ``input_path`` and
    ``limit_violations`` (with ``limit_violations_by_layer``): every message beyond 16 bits and state beyond 24
    bits in the network, read from the SDNN process's Vars (``messages_over_16bit``, ``states_over_24bit``),
    which its one-process model writes every Lava step; netx's blocks count nothing, so under ``sdnn_model
    netx`` they are counted by replaying the episode through the bit-exact emulator
    (``netx.emulator_controller.replay_counts``).

    ``sigma_delta`` is the SigmaDelta model of the CPU run (``chip``, the default: lava 0.10.0's stock model,
    which reproduces lava-dl's hardware-test ground truth, or ``corrected``); Loihi 2 runs its own arithmetic,
    so ``loihi2`` refuses ``corrected``. ``input_path`` is
    ``build_graph``'s (``host``, the chip's graph, by default); the episodes' ``timing`` records it.
    ``stall_s`` bounds the time without a completed Lava step (``neuroflyer.lava_runtime``'s watchdog).
    ``sdnn_model`` is the SDNN process's model (``netx.run_config.SDNN_MODELS``; None: ``one-process`` on
    ``lava-cpu``, ``netx`` on ``loihi2``, the only one there); the episodes' ``timing`` records it.

    Raises:
        ValueError / BackendUnavailable: unknown backend, or loihi2 without lava-loihi (before anything builds).
        NetxError: the netx file is unusable (``neuroflyer.netx.validate``), an unknown SigmaDelta model, SDNN
            model or input path, or a CPU-only one on ``loihi2``.
        LavaRunError: a model process failed or stalled (``LavaStalled``); ``.episodes`` holds what was flown.
        LavaInterrupted: the run was interrupted; ``.episodes`` holds what was flown.
    """
    require_backend(backend)
    check_model(sigma_delta)
    check_input_path(backend, input_path)
    sdnn_model = check_sdnn_model(backend, sdnn_model or default_sdnn_model(backend))
    if backend == "loihi2" and sigma_delta != CHIP:
        raise NetxError(
            f"--sigma-delta {sigma_delta} is a CPU model; Loihi 2 runs its own arithmetic (give 'chip' or nothing)"
        )
    path, _ = load_checked(net_path)
    episodes: list[Episode] = []
    for seed in seeds:
        try:
            episode = fly_lava_episode(
                backend,
                path,
                env_cfg,
                int(seed),
                steps_per_control,
                input_path,
                sigma_delta,
                stall_s,
                sdnn_model,
            )
        except (LavaRunError, LavaInterrupted) as exc:
            exc.episodes = [*episodes, *([exc.partial] if exc.partial is not None else [])]
            raise
        episodes.append(episode)
        if progress is not None:
            t = episode.timing
            progress(
                f"{backend} {env_cfg.task.name} seed {seed}: final {100 * episode.final_position_m:.3f} cm, "
                f"{episode.final_orientation_deg:.3f} deg ({t['ms_per_lava_step']:.2f} ms per Lava step)"
            )
    return episodes


def fly_lava_episode(
    backend: str,
    net_path: str | Path | None,
    env_cfg: EnvConfig,
    seed: int,
    steps_per_control: int | None = None,
    input_path: str = HOST_INPUT,
    sigma_delta: str = DEFAULT_MODEL,
    stall_s: float | None = STALL_TIMEOUT_S,
    sdnn_model: str | None = None,
) -> Episode:
    """One episode of ``fly_lava_episodes``."""
    sdnn_model = check_sdnn_model(backend, sdnn_model or default_sdnn_model(backend))
    # Named after this process: a run killed by SIGKILL leaves it behind, and the next run removes it.
    with run_tempdir("neuroflyer-lava-") as tmp:
        record_path = str(tmp / "record.npy")
        new_record_file(record_path, env_cfg.episode_length)
        progress_path = str(Path(tmp) / "progress.npy")
        new_progress_file(progress_path)
        graph = build_graph(
            net_path,
            env_cfg,
            seed,
            backend=backend,
            steps_per_control=steps_per_control,
            input_path=input_path,
            record_path=record_path,
            progress_path=progress_path,
            sigma_delta=sigma_delta,
        )
        profilers = None
        if backend == "loihi2":
            run_cfg, profilers = loihi2_config(graph.num_steps)
        else:
            run_cfg = sim_config(sigma_delta, sdnn_model=sdnn_model)

        def read() -> Episode:
            return read_record(record_path, env_cfg.task.name, seed, env_cfg.control_dt)

        try:
            counts, timing = run_graph(
                graph.env,
                run_cfg,
                graph.num_steps,
                lambda: read_counts(graph, sdnn_model == ONE_PROCESS),
                progress=lambda: read_progress(progress_path),
                stall_s=stall_s,
            )
        except (LavaRunError, LavaInterrupted) as exc:
            exc.partial = read()
            done = 0 if exc.partial is None else len(exc.partial.steps)
            exc.args = (
                f"Lava closed loop, {env_cfg.task.name} seed {seed}: stopped after {done} of "
                f"{graph.episode_length} control steps: {exc.args[0]}",
            )
            raise
        episode = read()
    if sdnn_model != ONE_PROCESS:  # netx's blocks count nothing: the emulator replays what they were fed
        from neuroflyer.netx.emulator_controller import replay_counts

        counts.update(
            replay_counts(
                path_of(net_path), episode.observations, graph.steps_per_control, sigma_delta, input_path
            )
        )
    episode.counts = {**counts, "sigma_delta_model": sigma_delta, "input_path": input_path}
    episode.timing = {
        **timing,
        "sigma_delta_model": sigma_delta,
        "input_path": input_path,
        "sdnn_model": sdnn_model,
        "steps_per_control": graph.steps_per_control,
        **(profilers.summary() if profilers is not None else {}),
    }
    return episode


def read_counts(graph: LavaGraph, sdnn_counts: bool = True) -> dict:
    """The host processes' counters and, with ``sdnn_counts`` (the SDNN's one-process model), the SDNN
    process's limit Vars as ``limit_violations`` and ``limit_violations_by_layer`` (the runtime must be paused,
    i.e. after a run)."""
    counts = {
        "saturated_observations": int(graph.quantize.saturated.get()[0]),
        "saturated_actions": int(graph.dequantize.saturated.get()[0]),
        "output_overflows_24bit": int(graph.dequantize.overflow.get()[0]),
        "input_messages_saturated_16bit": int(graph.quantize.messages_saturated.get()[0]),
    }
    if sdnn_counts:
        from neuroflyer.netx.emulator_counts import LimitViolations

        net = graph.net
        over = [
            np.rint(v.get()).astype(np.int64)[:, None]
            for v in (net.messages_over_16bit, net.states_over_24bit)
        ]
        counts.update(LimitViolations(list(net.layer_names), *over).robot(0))
    return counts


def new_progress_file(path: str) -> None:
    """A zeroed progress file for ``MujocoEnv(progress_path=...)`` (one int64: the last Lava step completed)."""
    np.save(path, np.zeros(1, np.int64))


def read_progress(path: str) -> int:
    """The Lava step the environment process completed last (0 before the first, or if unreadable)."""
    try:
        return int(np.load(path, mmap_mode="r")[0])
    except (OSError, ValueError, IndexError):
        return 0
