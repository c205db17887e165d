"""The Loihi 2 run as Intel's own benchmarks measure it: host and board options, and the profiler arithmetic.

Written against lava-loihi's documented interface (lava's ``lava.utils.loihi``, lava-dl's PilotNet
``benchmark.ipynb``, Intel's YOLO-KP ``benchmark_unthrottled.py``; see ``shared/research/loihi2_path_energy.md``
sections 1.2-1.3), not run here: lava-loihi is distributed to INRC members only, and without it the loihi2
backend is refused before anything flies (``neuroflyer.netx.run_config``).

An evaluation flies each loihi2 episode twice:

* a **timing pass** with no profiler attached (profilers slow the run), which gives the pose metrics and the
  wall time per step;
* a **power pass** of the same seed, long enough for the power readings (``power_steps`` Lava steps; Intel's
  notebooks use 2,000-10,000), with ``Loihi2Power`` and ``Loihi2ExecutionTime`` attached.

From the power pass: energy per step and per action, total and dynamic, with the idle chips' static power
subtracted on multi-chip boards (a Kapoho Point has 8 chips and the network uses 1), the VDD / VDDM / VDDIO
split, and host, management and execution time per step.
"""

from __future__ import annotations

import contextvars
import math
from contextlib import contextmanager
from dataclasses import asdict, dataclass

import numpy as np

from neuroflyer.errors import NeuroflyerError

MULTI_CHIP_PARTITIONS = {"kp": 8, "kp_stack": 8, "kp_build": 8}
"""Chips per board of the partitions Intel's notebooks treat as multi-chip (lava-dl ``benchmark.ipynb``)."""
CHIP_GENERATIONS = ("N3B2", "N3B3", "N3C1", "N3D1")
"""``lava.utils.loihi.ChipGeneration`` values for Loihi 2 (N3B3: most INRC systems; N3C1: the paper's board)."""


@dataclass(frozen=True)
class Loihi2Options:
    """Where and how the loihi2 backend runs."""

    loihi_gen: str = "N3B3"
    """Chip generation (``--loihi-gen``); the paper's Kapoho Point N3C1 board needs N3C1."""
    partition: str | None = None
    """SLURM partition (``--partition``, e.g. ``kp`` or ``oheogulch``): ``use_slurm_host(partition=...)``."""
    board: str | None = None
    """SLURM board (node) name instead of a partition: ``use_slurm_host(board=...)``."""
    host: str | None = None
    """Address of a board's host reached over Ethernet without SLURM: ``use_ethernet_host(host)``."""
    host_binary: str = "nxcore/bin/nx_driver_server"
    """The nxcore driver on that host (``use_ethernet_host``'s default)."""
    num_chips: int | None = None
    """Chips on the board; None: 8 for Kapoho Point partitions, else 1."""
    active_chips: int = 1
    """Chips the network occupies (the 12-64-64-6 SDNN fits one)."""
    power_steps: int = 10_000
    """Lava steps of each power pass (0: no power pass, energy from the op-count model)."""

    @property
    def chips(self) -> int:
        return self.num_chips or MULTI_CHIP_PARTITIONS.get(self.partition or "", 1)

    def power_episode_length(self, steps_per_control: int) -> int:
        """Control steps of a power pass of at least ``power_steps`` Lava steps."""
        return math.ceil(self.power_steps / max(int(steps_per_control), 1))

    def as_dict(self) -> dict:
        return {**asdict(self), "chips": self.chips}


_SESSION: contextvars.ContextVar = contextvars.ContextVar("loihi2_session", default=(Loihi2Options(), True))


@contextmanager
def loihi2_session(options: Loihi2Options, profile: bool):
    """Within the block, loihi2 runs use ``options`` and attach the profilers only if ``profile``."""
    token = _SESSION.set((options, bool(profile)))
    try:
        yield
    finally:
        _SESSION.reset(token)


def current_session() -> tuple[Loihi2Options, bool]:
    """``(options, profile)`` for the run being configured (outside a session: defaults, profilers on)."""
    return _SESSION.get()


class BoardUnreachable(NeuroflyerError, RuntimeError):
    """lava-loihi's board set-up refused; nothing was compiled."""


def apply_host(options: Loihi2Options) -> str:
    """Point lava-loihi at the board: an Ethernet host, or SLURM (partition or board). Returns which.

    Raises:
        BoardUnreachable: lava's set-up refused (no SLURM controller, a board or partition that is down or
            unknown, a host that does not answer ``ping``); the message is lava's, on one line.
    """
    from lava.utils import loihi

    gen = loihi.ChipGeneration[options.loihi_gen]
    if options.host:
        how = f"--loihi-host {options.host}"
    else:
        how = f"--board {options.board}" if options.board else f"--partition {options.partition}"
    try:
        if options.host:
            loihi.use_ethernet_host(
                host_address=options.host, host_binary_path=options.host_binary, loihi_gen=gen
            )
            return "ethernet"
        loihi.use_slurm_host(partition=options.partition, board=options.board, loihi_gen=gen)
        return "slurm"
    except (ImportError, ValueError, OSError) as exc:
        raise BoardUnreachable(
            f"selecting the Loihi 2 board ({how}) failed: {type(exc).__name__}: {exc}"
        ) from exc


def execution_time_profiler(num_steps: int):
    """``Loihi2ExecutionTime`` that holds a whole run: bins of several steps once the run outgrows the buffer."""
    from lava.utils import loihi2_profiler

    buffer = min(int(num_steps), 1024)
    return loihi2_profiler.Loihi2ExecutionTime(
        t_start=1, t_end=int(num_steps), buffer_size=buffer, bin_size=math.ceil(num_steps / buffer)
    )


def _mean(obj, attr: str) -> float | None:
    value = getattr(obj, attr, None)
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    return float(arr.mean()) if arr.size else None


def power_figures(power, execution_time, num_chips: int = 1, active_chips: int = 1) -> dict:
    """Intel's benchmark arithmetic on the profilers after a run (``benchmark.ipynb``, YOLO-KP script).

    Per-chip static power is the board's measured static power divided by its chips; the idle chips' share is
    subtracted from every rail's total, and what remains above the active chips' static power is dynamic.
    Energy per step is power times the chip's mean time per step (``avg_time_per_step``, microseconds).
    """
    us_per_step = _mean(execution_time, "avg_time_per_step")
    out: dict = {"chip_us_per_step": us_per_step, "num_chips": num_chips, "active_chips": active_chips}
    for key, attr in (
        ("execution_us_per_step", "execution_time_per_step"),
        ("management_us_per_step", "management_time_per_step"),
        ("host_us_per_step", "host_time_per_step"),
    ):
        out[key] = _mean(execution_time, attr)
    idle = num_chips - active_chips
    for rail in ("total", "vdd", "vddm", "vddio"):
        total_w = _mean(power, f"{rail}_power")
        static_w = _mean(power, f"static_{rail}_power")
        if total_w is None or static_w is None:
            continue
        per_chip = static_w / num_chips
        board_w = total_w - idle * per_chip  # the idle chips' static draw is not this network's
        dynamic_w = board_w - active_chips * per_chip
        out[f"{rail}_power_w"] = board_w
        out[f"{rail}_static_power_w"] = active_chips * per_chip
        out[f"{rail}_dynamic_power_w"] = dynamic_w
        if us_per_step is not None:
            out[f"{rail}_energy_j_per_step"] = board_w * us_per_step * 1e-6
            out[f"{rail}_dynamic_energy_j_per_step"] = dynamic_w * us_per_step * 1e-6
    return out


def measured_energy(figures: dict, steps_per_control: int) -> dict | None:
    """Per-action energy from ``power_figures`` (K steps per action), or None when the profilers gave none."""
    total = figures.get("total_energy_j_per_step")
    dynamic = figures.get("total_dynamic_energy_j_per_step")
    if total is None or dynamic is None:
        return None
    k = int(steps_per_control)
    return {
        "energy_source": "measured:loihi2power",
        "energy_j_per_inference": k * total,
        "dynamic_energy_j_per_inference": k * dynamic,
        "static_energy_j_per_inference": k * (total - dynamic),
    }
