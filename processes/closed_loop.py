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
from neuroflyer.lava_runtime import LavaInterrupted, LavaRunError, run_graph
from neuroflyer.netx.host import ControlClock
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import NetxNetwork, load_network
from neuroflyer.netx.run_config import HOST_INPUT, ONE_PROCESS, LavaOptions, lava_options, require_backend
from neuroflyer.netx.validate import load_astrobee_sdnn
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
    clock: ControlClock
    """K Lava steps per control step after P pre-roll steps (the flight's codec's, ``netx.host``)."""
    adapters: list = field(default_factory=list)
    """Embedded I/O adapters between host and chip (loihi2 only)."""

    @property
    def episode_length(self) -> int:
        return self.env.env_cfg.episode_length

    @property
    def num_steps(self) -> int:
        """Lava steps of the whole episode (the clock's)."""
        return self.clock.episode_steps(self.episode_length)


@dataclass(frozen=True)
class Flown:
    """A netx file the closed loop flies, read and checked once (``load_flown``); what every part of the flight
    takes instead of reading the file again."""

    path: Path
    """The file (netx's own blocks read it, for ``--sdnn-model netx`` and on Loihi 2)."""
    net: NetxNetwork
    """Its network (``netx.network.load_network``)."""
    meta: SdnnMetadata
    """Its metadata (the host codec)."""


def load_flown(net_path: str | Path | None) -> Flown:
    """Read and validate a netx file for the closed loop before any Lava process exists (``NetxError`` if
    unusable): ``neuroflyer.netx.validate.load_astrobee_sdnn``, the check every backend and ``verify`` use."""
    path = path_of(net_path)
    return Flown(path, *load_astrobee_sdnn(path))


def load_checked(net_path: str | Path | None) -> tuple[Path, SdnnMetadata]:
    """``load_flown``'s file and metadata."""
    flown = load_flown(net_path)
    return flown.path, flown.meta


def flown_of(net: str | Path | Flown | None) -> Flown:
    """``net`` if already read, else ``load_flown(net)``."""
    return net if isinstance(net, Flown) else load_flown(net)


def path_of(net_path: str | Path | None) -> Path:
    """The netx file a closed loop flies: ``net_path``, or the shipped SDNN."""
    from neuroflyer.models.shipped import DEFAULT_NET

    return Path(net_path) if net_path is not None else DEFAULT_NET


def build_graph(
    net: str | Path | Flown | None,
    env_cfg: EnvConfig,
    seed: int,
    options: LavaOptions | str = "lava-cpu",
    *,
    steps_per_control: int | None = None,
    record_path: str | None = None,
    progress_path: str | None = None,
) -> LavaGraph:
    """Build and connect the closed-loop graph (nothing is compiled or started).

    Args:
        net: netx file with the project's metadata (None: the shipped ``DEFAULT_NET``), or one already read
            (``load_flown``).
        env_cfg: environment settings (task, episode length, dynamics scales, ...).
        seed: episode seed.
        options: the run's options (``netx.run_config.LavaOptions``; a backend's name: its defaults); the
            backend is refused here when it cannot run (``require_backend``). The input path: ``host`` (the
            chip's graph): the quantize process Delta-encodes with 16-bit messages and netx's Input block is
            skipped; ``netx`` (CPU only): quantized integers into the Input block's Delta neuron.
        steps_per_control: K; None takes the file's ``steps_per_control``. 1 is the pipelined mode.
        record_path: passed to ``MujocoEnv`` (the per-step record that survives a failure).
        progress_path: passed to ``MujocoEnv`` (the Lava step it completed last, for the runner's watchdog).
    """
    options = lava_options(options)
    require_backend(options.backend)
    flown = flown_of(net)
    from neuroflyer.processes.mujoco_env.process import MujocoEnv

    meta = flown.meta
    codec = meta.codec.replace(steps_per_control=int(steps_per_control or meta.codec.steps_per_control))
    env = MujocoEnv(
        seed=seed,
        clock=codec.clock,
        env_cfg=env_cfg,
        record_path=record_path,
        progress_path=progress_path,
    )
    sdnn = connect_sdnn(flown.path, codec, options, network=flown.net)
    env.obs_out.connect(sdnn.quantize.inp)
    sdnn.dequantize.out.connect(env.act_in)
    return LavaGraph(env, sdnn.quantize, sdnn.net, sdnn.dequantize, meta, codec.clock, sdnn.adapters)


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
    options: LavaOptions | str = "lava-cpu",
    *,
    network: NetxNetwork | None = None,
) -> SdnnChain:
    """Build the SDNN's three processes from a checked netx file and its host codec, and connect them.

    The input path of ``options`` (``netx.run_config.LavaOptions``): ``host`` (the chip's graph, the default)
    runs the Input layer's Delta encoding in the quantize process, with 16-bit messages, and skips netx's Input
    block; ``netx`` (CPU only) feeds the quantized observation into the Input block. On Loihi 2 the embedded I/O
    adapters sit between host and chip, and the output's unsigned 24-bit words are sign-extended by the
    dequantize process. Its ``sigma_delta`` is the SigmaDelta model of the SDNN's one-process model (``Sdnn``);
    which of its models runs is the run configuration's choice (``LavaOptions.run_config``). ``network`` is the
    file's network where it is already read (None: read here).
    """
    from neuroflyer.processes.dequantize.process import Dequantize
    from neuroflyer.processes.quantize.process import Quantize
    from neuroflyer.processes.sdnn.process import Sdnn

    options = lava_options(options)
    on_chip = options.backend == "loihi2"
    host_delta = options.input_path == HOST_INPUT
    network = load_network(path) if network is None else network
    quantize = Quantize(
        codec=codec, shape=(network.n_in,), delta_encode=host_delta, vth=network.layers[0].vth
    )
    dequantize = Dequantize(codec=codec, sign_extend=on_chip)
    # skip_layers=1 drops the Input block; the first Dense then takes the host's 16-bit graded messages.
    net = Sdnn(
        net_config=path,
        skip_layers=1 if host_delta else 0,
        sigma_delta=options.sigma_delta,
        network=network.without_input() if host_delta else network,
    )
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
    options: LavaOptions | str,
    net: str | Path | Flown | None,
    env_cfg: EnvConfig,
    seeds: Sequence[int],
    progress: Callable[[str], None] | None = None,
    steps_per_control: int | None = None,
) -> list[Episode]:
    """Fly one episode per seed in Lava, ``env_cfg.episode_length`` control steps each, a fresh network each.

    Each episode is one ``run(RunSteps(P + K * episode_length))`` call (the codec's ``ControlClock``). The
    returned episodes carry ``timing`` (compile, start-up and run seconds, wall ms per Lava step, profiler
    figures on Loihi 2, the options' SigmaDelta model, input path and SDNN model) and ``counts``: saturated
    observation and action entries, 24-bit overflows of the output, input messages the host Delta encoder
    saturated at 16 bits, ``sigma_delta_model``, ``input_path`` and
    ``limit_violations`` (with ``limit_violations_by_layer``): every message beyond 16 bits and state beyond 24
    bits in the network, read from the SDNN process's Vars (``messages_over_16bit``, ``states_over_24bit``),
    which its one-process model writes every Lava step; netx's blocks count nothing, so under ``sdnn_model
    netx`` they are counted by replaying the episode through the bit-exact emulator
    (``netx.emulator_controller.replay_counts``).

    ``options`` are the run's (``netx.run_config.LavaOptions``, checked when made; a backend's name: its
    defaults): the backend, the SigmaDelta model of the CPU run (``chip``, lava 0.10.0's stock model, or
    ``corrected``; Loihi 2 runs its own arithmetic), the input path (``host``, the chip's graph, by default),
    the SDNN process's model and the watchdog's bound (``neuroflyer.lava_runtime``). ``net`` is the file, or
    one already read (``load_flown``; ``SdnnPolicy`` passes what it holds): the parent process reads it once.

    Raises:
        NetxError: unknown or unusable options (before anything builds), or an unusable netx file
            (``neuroflyer.netx.validate``).
        BackendUnavailable: loihi2 without lava-loihi (before anything builds).
        LavaRunError: a model process failed or stalled (``LavaStalled``); ``.episodes`` holds what was flown.
        LavaInterrupted: the run was interrupted; ``.episodes`` holds what was flown.
    """
    options = lava_options(options)
    require_backend(options.backend)
    flown = flown_of(net)
    episodes: list[Episode] = []
    for seed in seeds:
        try:
            episode = fly_lava_episode(options, flown, env_cfg, int(seed), steps_per_control)
        except (LavaRunError, LavaInterrupted) as exc:
            exc.episodes = [*episodes, *([exc.partial] if exc.partial is not None else [])]
            raise
        episodes.append(episode)
        if progress is not None:
            t = episode.timing
            progress(
                f"{options.backend} {env_cfg.task.name} seed {seed}: final {100 * episode.final_position_m:.3f} "
                f"cm, {episode.final_orientation_deg:.3f} deg ({t['ms_per_lava_step']:.2f} ms per Lava step)"
            )
    return episodes


def fly_lava_episode(
    options: LavaOptions,
    flown: Flown,
    env_cfg: EnvConfig,
    seed: int,
    steps_per_control: int | None = None,
) -> Episode:
    """One episode of ``fly_lava_episodes``, of a file already read."""
    # Named after this process: a run killed by SIGKILL leaves it behind, and the next run removes it.
    with run_tempdir("neuroflyer-lava-") as tmp:
        record_path = str(tmp / "record.npy")
        new_record_file(record_path, env_cfg.episode_length)
        progress_path = str(Path(tmp) / "progress.npy")
        new_progress_file(progress_path)
        graph = build_graph(
            flown,
            env_cfg,
            seed,
            options,
            steps_per_control=steps_per_control,
            record_path=record_path,
            progress_path=progress_path,
        )

        def read() -> Episode:
            return read_record(record_path, env_cfg.task.name, seed, env_cfg.control_dt)

        def stopped(partial: Episode | None) -> str:
            done = 0 if partial is None else len(partial.steps)
            return f"{env_cfg.task.name} seed {seed}: stopped after {done} of {graph.episode_length} control steps"

        return run_episode(graph, options, flown, progress_path, read, stopped)


def run_episode(graph, options: LavaOptions, flown: Flown, progress_path: str, read, stopped):
    """Run a built closed-loop ``graph`` (this module's or ``gym_loop``'s) for its ``num_steps`` Lava steps and
    return ``read()``'s episode with its ``counts`` and ``timing``.

    The counts are the host processes' and the network's limit violations: read from the ``Sdnn`` process's
    Vars under the one-process model; netx's blocks count nothing, so under ``netx`` the emulator replays the
    episode's observations (``netx.emulator_controller.replay_counts``, bit-exact with the run).

    Raises:
        LavaRunError / LavaInterrupted: as ``run_graph``; ``.partial`` is ``read()``, and the message starts
            with ``stopped(partial)``.
    """
    run_cfg, profilers = options.run_config(graph.num_steps)
    try:
        counts, timing = run_graph(
            graph.env,
            run_cfg,
            graph.num_steps,
            lambda: read_counts(graph, options.model == ONE_PROCESS),
            progress=lambda: read_progress(progress_path),
            stall_s=options.stall_s,
        )
    except (LavaRunError, LavaInterrupted) as exc:
        exc.partial = read()
        exc.args = (f"Lava closed loop, {stopped(exc.partial)}: {exc.args[0] if exc.args else exc}",)
        raise
    episode = read()
    k = graph.clock.steps_per_control
    if options.model != ONE_PROCESS:  # netx's blocks count nothing: the emulator replays what they were fed
        from neuroflyer.netx.emulator_controller import replay_counts

        loaded = (flown.net, flown.meta)
        counts.update(
            replay_counts(
                flown.path, episode.observations, k, options.sigma_delta, options.input_path, loaded
            )
        )
    episode.counts = {**counts, "sigma_delta_model": options.sigma_delta, "input_path": options.input_path}
    episode.timing = {
        **timing,
        **options.timing(),
        "steps_per_control": k,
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
