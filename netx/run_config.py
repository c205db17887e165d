"""The run configurations of every Lava run of a netx SDNN here: ``lava-cpu`` (fixed point on the CPU, one
SigmaDelta model) and ``loihi2`` (the chip), and which of them can run in this installation.

``loihi2`` needs lava-loihi, Intel's extension for INRC members. Without it lava 0.10.0's ``Loihi2HwCfg()``
fails deep inside with ``NameError: CLoihiProcessModel``, so the backend is refused here first, before any
process is built or compiled.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from neuroflyer.errors import NeuroflyerError
from neuroflyer.lava_runtime import STALL_TIMEOUT_S
from neuroflyer.netx.sigma_delta import CHIP, DEFAULT_MODEL, check_model, is_corrected

LAVA_BACKENDS = ("lava-cpu", "loihi2")
"""Backends that fly inside a Lava process graph, one robot per run."""

HOST_INPUT = "host"
"""The chip's input path, the default on every backend: the quantize process runs the Input block's Delta
encoder on the host (16-bit messages, saturated there with the remainder carried to later steps) and netx's
Input block is skipped (``skip_layers=1``), so the first Dense receives graded spikes from the host."""
NETX_INPUT = "netx"
"""The CPU-only alternative: quantized integers into netx's own Input block (its Delta neuron's ``a_in``), whose
messages are unbounded int32. It agrees with ``host`` while no input message exceeds 16 bits."""
INPUT_PATHS = (HOST_INPUT, NETX_INPUT)
"""Where the observation's Delta encoding runs (``--input-path``)."""

ONE_PROCESS = "one-process"
"""The CPU default: the SDNN process (``neuroflyer.processes.sdnn``) runs the whole network in one OS process,
its fixed-point ``PyLoihiProcessModel`` stepping the bit-exact emulator (``neuroflyer.netx.emulator``)."""
NETX_MODELS = "netx"
"""The reference: the SDNN process expands into lava-dl's ``netx.hdf5.Network``, whose blocks run lava's own
fixed-point CPU models, one OS process per Dense and per neuron layer; what Loihi 2 always runs (on its cores)."""
SDNN_MODELS = (ONE_PROCESS, NETX_MODELS)
"""The SDNN process's models one can choose (``--sdnn-model``)."""
DEFAULT_SDNN_MODEL = ONE_PROCESS
"""What ``lava-cpu`` runs unless told otherwise."""

LOIHI_MISSING = (
    "the loihi2 backend needs lava-loihi (Intel's Lava extension for Loihi 2: its compiler, the embedded I/O "
    "adapters lava.proc.embedded_io and the profilers lava.utils.loihi2_profiler), which is not installed here. "
    "It is distributed to members of Intel's Neuromorphic Research Community (INRC); on an INRC host with a Loihi 2 "
    "system, point NF_LOIHI_WHEELS at the folder of Intel's lava-loihi and nxcore wheels and run ./nf again (it "
    "installs them after every sync; docs/loihi2_first_run.md), or fly on the CPU with --backend lava-cpu."
)


class BackendUnavailable(NeuroflyerError, RuntimeError):
    """A backend that cannot run in this installation; the message says what to install."""


@dataclass(frozen=True)
class LavaOptions:
    """How a Lava flight of a netx SDNN runs: every option of the run, checked together once, when made.

    ``nf.fly``, ``fly``, ``eval`` (and ``--stress``), ``demo``, ``sweep``, the study's commands and the workers'
    units all hand one of these to ``neuroflyer.processes.closed_loop.fly_lava_episodes``; ``on(backend)`` is
    the same options for another backend (checked again).

    Raises:
        NetxError: an unknown backend, SigmaDelta model, input path or SDNN model, a CPU-only one on
            ``loihi2``, or a watchdog bound that is not a positive number of seconds.
    """

    backend: str = "lava-cpu"
    """``lava-cpu`` or ``loihi2`` (``LAVA_BACKENDS``); whether it can run here is ``require_backend``'s."""
    sigma_delta: str = DEFAULT_MODEL
    """The SigmaDelta arithmetic of the CPU run (``netx.sigma_delta``: ``chip``, lava 0.10.0's stock model, or
    ``corrected``); Loihi 2 runs its own, so ``loihi2`` takes ``chip`` only."""
    input_path: str = HOST_INPUT
    """``host`` (the chip's graph: the host Delta-encodes, 16-bit messages) or ``netx`` (CPU only: netx's
    Input block); ``INPUT_PATHS``."""
    sdnn_model: str | None = None
    """The SDNN process's model (``SDNN_MODELS``); None: the backend's own (``default_sdnn_model``: one-process
    on ``lava-cpu``, netx on ``loihi2``). ``model`` is the one that runs."""
    stall_s: float | None = STALL_TIMEOUT_S
    """The watchdog's bound in seconds without a completed Lava step (``neuroflyer.lava_runtime``); None: off."""

    def __post_init__(self) -> None:
        from neuroflyer.netx.errors import NetxError

        if self.backend not in LAVA_BACKENDS:
            raise NetxError(
                f"unknown Lava backend {self.backend!r}; choose one of {', '.join(LAVA_BACKENDS)}"
            )
        check_model(self.sigma_delta)
        check_input_path(self.backend, self.input_path)
        check_sdnn_model(self.backend, self.model)
        if self.backend == "loihi2" and self.sigma_delta != CHIP:
            raise NetxError(
                f"--sigma-delta {self.sigma_delta} is a CPU model; Loihi 2 runs its own arithmetic (give 'chip' "
                "or nothing)"
            )
        stall = self.stall_s
        if stall is not None and not (
            isinstance(stall, int | float)
            and not isinstance(stall, bool)
            and math.isfinite(stall)
            and stall > 0
        ):
            raise NetxError(
                f"the stall timeout must be a positive number of seconds or None (off), got {stall!r}"
            )

    @property
    def model(self) -> str:
        """The SDNN process's model that runs: ``sdnn_model``, or the backend's own."""
        return self.sdnn_model or default_sdnn_model(self.backend)

    def on(self, backend: str) -> LavaOptions:
        """These options for ``backend`` (checked for it)."""
        return dataclasses.replace(self, backend=backend)

    def run_config(self, num_steps: int):
        """``(run_cfg, Loihi2Profilers or None)`` of a run of ``num_steps`` Lava steps: ``loihi2_config`` on
        ``loihi2``, else ``sim_config`` of the SigmaDelta and SDNN models."""
        if self.backend == "loihi2":
            return loihi2_config(num_steps)
        return sim_config(self.sigma_delta, sdnn_model=self.model), None

    def timing(self) -> dict:
        """What an episode's ``timing`` records of the options."""
        return {
            "sigma_delta_model": self.sigma_delta,
            "input_path": self.input_path,
            "sdnn_model": self.model,
        }


def lava_options(backend: LavaOptions | str = "lava-cpu") -> LavaOptions:
    """``backend`` if it is ``LavaOptions``, else the default options on the backend it names."""
    return backend if isinstance(backend, LavaOptions) else LavaOptions(backend=backend)


def loihi2_available() -> bool:
    """Whether lava-loihi can be imported (lava's own probe: ``lava.utils.loihi.is_installed``)."""
    from lava.utils import loihi

    return loihi.is_installed() and loihi.is_installed("lava.proc.embedded_io")


def require_backend(backend: str) -> None:
    """Raise unless ``backend`` can run here: ``NetxError`` for an unknown name, ``BackendUnavailable`` else."""
    from neuroflyer.netx.errors import NetxError

    if backend not in LAVA_BACKENDS:
        raise NetxError(f"unknown Lava backend {backend!r}; choose one of {', '.join(LAVA_BACKENDS)}")
    if backend == "loihi2" and not loihi2_available():
        raise BackendUnavailable(LOIHI_MISSING)
    if backend == "loihi2":
        from neuroflyer.compat import lava

        conflict = lava.loihi_conflict()
        if conflict is not None:
            raise BackendUnavailable(conflict)


def check_input_path(backend: str, input_path: str) -> str:
    """``input_path`` if ``backend`` can take it (``NetxError`` names the choices otherwise)."""
    from neuroflyer.netx.errors import NetxError

    if input_path not in INPUT_PATHS:
        raise NetxError(f"unknown input path {input_path!r}; choose one of {', '.join(INPUT_PATHS)}")
    if backend == "loihi2" and input_path != HOST_INPUT:
        raise NetxError(
            f"--input-path {input_path} runs netx's Input block on the CPU; on Loihi 2 the host encodes ('host')"
        )
    return input_path


def check_sdnn_model(backend: str, sdnn_model: str) -> str:
    """``sdnn_model`` if ``backend`` can run it (``NetxError`` in one line otherwise): Loihi 2 runs netx's blocks."""
    from neuroflyer.netx.errors import NetxError

    if sdnn_model not in SDNN_MODELS:
        raise NetxError(f"unknown SDNN model {sdnn_model!r}; choose one of {', '.join(SDNN_MODELS)}")
    if backend == "loihi2" and sdnn_model != NETX_MODELS:
        raise NetxError(
            f"--sdnn-model {sdnn_model} is a CPU model; on Loihi 2 the SDNN expands into netx's blocks ('netx')"
        )
    return sdnn_model


def default_sdnn_model(backend: str) -> str:
    """The SDNN model ``backend`` runs unless told otherwise: ``one-process`` on the CPU, ``netx`` on Loihi 2."""
    return NETX_MODELS if backend == "loihi2" else DEFAULT_SDNN_MODEL


def sim_config(
    sigma_delta: str = DEFAULT_MODEL, extra: dict | None = None, sdnn_model: str = DEFAULT_SDNN_MODEL
):
    """``Loihi2SimCfg`` on the fixed-point CPU models, with the SigmaDelta and SDNN models chosen by name.

    Lava 0.10.0's ``select`` takes, for a process with several models, the ``SubProcessModel`` when
    ``select_sub_proc_model`` is set and it has exactly one, else the first ``PyProcessModel`` with the
    ``select_tag``. The SDNN process has one of each (``neuroflyer.processes.sdnn.models``); every other process
    here has either one model or no ``SubProcessModel``, so the flag decides the SDNN's model and nothing else.

    Args:
        sigma_delta: ``chip`` keeps lava 0.10.0's stock ``PySigmaDeltaModelFixed``; ``corrected`` selects
            ``PySigmaDeltaModelFixedCorrected`` (lava PR #875, merged after 0.10.0) for ``SigmaDelta``.
        extra: more ``{Process class: ProcessModel class}`` exceptions (ring buffers, injectors, ...).
        sdnn_model: ``one-process`` (the emulator in one ``PyLoihiProcessModel``) or ``netx`` (the expansion into
            netx's blocks and lava's CPU models, the reference); ``SDNN_MODELS``.
    """
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.sdn.process import SigmaDelta

    exceptions = {}
    if is_corrected(sigma_delta):
        from neuroflyer.netx.lava_models import PySigmaDeltaModelFixedCorrected

        exceptions[SigmaDelta] = PySigmaDeltaModelFixedCorrected
    exceptions.update(extra or {})
    return Loihi2SimCfg(
        select_tag="fixed_pt",
        select_sub_proc_model=check_sdnn_model("lava-cpu", sdnn_model) == NETX_MODELS,
        exception_proc_model_map=exceptions,
    )


@dataclass
class Loihi2Profilers:
    """lava-loihi's profilers attached to a hardware run; read them after the run."""

    power: Any
    """``lava.utils.loihi2_profiler.Loihi2Power``: board power over the run."""
    execution_time: Any
    """``lava.utils.loihi2_profiler.Loihi2ExecutionTime``: chip time per step and per phase."""
    num_chips: int = 1
    """Chips on the board (their static power is measured together)."""
    active_chips: int = 1
    """Chips the network occupies."""

    def summary(self) -> dict:
        """Intel's benchmark figures: power per rail with idle chips subtracted, energy and time per step."""
        from neuroflyer.netx.loihi2 import power_figures

        return {"loihi2": power_figures(self.power, self.execution_time, self.num_chips, self.active_chips)}


def loihi2_config(num_steps: int):
    """``Loihi2HwCfg``, with lava-loihi's power and execution-time profilers unless this is a timing pass.

    ``select_sub_proc_model`` is set, so the SDNN process expands into netx's blocks (``sim_config`` says how
    lava 0.10.0 selects), which lava-loihi maps onto neurocores; its one-process CPU model never runs there.

    The options (board, chips) and whether to profile come from ``neuroflyer.netx.loihi2``'s session
    (default: profilers on). Written against lava-loihi's documented interface (the lava-dl netx hardware
    tests and PilotNet benchmark), not run here: lava-loihi is not installable without INRC access.

    Returns:
        ``(run_cfg, Loihi2Profilers or None)``.
    """
    require_backend("loihi2")
    from lava.magma.core.run_configs import Loihi2HwCfg

    from neuroflyer.netx.loihi2 import current_session, execution_time_profiler

    options, profile = current_session()
    if not profile:
        return Loihi2HwCfg(select_sub_proc_model=True), None
    from lava.utils import loihi2_profiler

    profilers = Loihi2Profilers(
        power=loihi2_profiler.Loihi2Power(num_steps=num_steps),
        execution_time=execution_time_profiler(num_steps),
        num_chips=options.chips,
        active_chips=options.active_chips,
    )
    # netx blocks are SubProcessModels over lava.proc processes that lava-loihi maps onto neurocores.
    cfg = Loihi2HwCfg(select_sub_proc_model=True, callback_fxs=[profilers.power, profilers.execution_time])
    return cfg, profilers
