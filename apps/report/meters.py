"""Energy meters: RAPL for the CPU, NVML for an NVIDIA GPU. Where one works its figures are ``measured:<meter>``.

A meter reads a cumulative energy counter in joules. ``measure`` runs a workload between two readings and
splits the energy into the static part (the idle power measured just before, times the workload's duration)
and the dynamic rest, as Zeus and Intel's Loihi 2 notebooks split theirs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

POWERCAP = Path("/sys/class/powercap")
"""Linux's RAPL interface (``intel-rapl:N`` package domains)."""


class RaplMeter:
    """The CPU packages' energy from Linux powercap RAPL counters (microjoules, wrapping at their range)."""

    name = "rapl"

    def __init__(self, root: Path = POWERCAP):
        self.domains = sorted(p for p in Path(root).glob("intel-rapl:*") if p.name.count(":") == 1)
        if not self.domains:
            raise OSError(f"no RAPL package domain under {root}")
        self._ranges = [int((d / "max_energy_range_uj").read_text()) for d in self.domains]
        self._last = self._raw()
        self._total_uj = 0

    def _raw(self) -> list[int]:
        return [int((d / "energy_uj").read_text()) for d in self.domains]

    def read_j(self) -> float:
        """Joules since the meter was made; a counter that wrapped adds its range."""
        now = self._raw()
        for i, (a, b) in enumerate(zip(self._last, now, strict=True)):
            self._total_uj += b - a if b >= a else b + self._ranges[i] - a
        self._last = now
        return self._total_uj * 1e-6


class NvmlMeter:
    """An NVIDIA GPU's total-energy counter through NVML (nvidia-ml-py; what Zeus reads), in millijoules."""

    name = "nvml"

    def __init__(self, index: int = 0):
        import pynvml  # nvidia-ml-py

        pynvml.nvmlInit()
        self._nvml = pynvml
        self._handle = pynvml.nvmlDeviceGetHandleByIndex(index)
        self._start = pynvml.nvmlDeviceGetTotalEnergyConsumption(self._handle)

    def read_j(self) -> float:
        return (self._nvml.nvmlDeviceGetTotalEnergyConsumption(self._handle) - self._start) * 1e-3


def find_meter(device: str = "cpu"):
    """The meter for work on ``device`` (``cpu``: RAPL, ``cuda``: NVML), or None where none can be read."""
    try:
        return NvmlMeter() if device == "cuda" else RaplMeter()
    except Exception:  # no counter, no permission, no library: every one means "estimate instead"
        return None


@dataclass
class Measurement:
    """Energy of one workload read from a meter."""

    total_j: float
    """Energy the meter counted during the workload."""
    static_j: float
    """Idle power (measured just before) times the workload's duration."""
    seconds: float
    """Wall time of the workload."""

    @property
    def dynamic_j(self) -> float:
        return self.total_j - self.static_j


def idle_power_w(meter, seconds: float = 0.5) -> float:
    """Mean power while this process sleeps (the rest of the machine keeps running, so it is an upper bound)."""
    e0, t0 = meter.read_j(), time.perf_counter()
    time.sleep(seconds)
    return (meter.read_j() - e0) / (time.perf_counter() - t0)


def measure(meter, workload: Callable[[], object], idle_w: float) -> Measurement:
    """Run ``workload`` between two readings of ``meter``."""
    e0, t0 = meter.read_j(), time.perf_counter()
    workload()
    seconds = time.perf_counter() - t0
    total = meter.read_j() - e0
    return Measurement(total_j=total, static_j=idle_w * seconds, seconds=seconds)
