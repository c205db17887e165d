"""The inference timing pass of the batched backends: latency per action at batch 1, and measured energy.

The flights themselves run many robots at once, which says nothing about one robot's latency. So after a
flight each episode's recorded observations are fed again, one action at a time, to a fresh batch-1
controller of the same backend (as the paper's GPU ran one robot): the mean wall time of a call is the
latency, its inverse the throughput. Where a meter exists the pass is repeated until it lasts long enough for
the counter, and the energy it counted is split into static and dynamic parts (``meters.measure``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

WARMUP_CALLS = 20
"""Calls before timing starts (torch's first calls allocate; the emulator's fill caches)."""
MIN_METER_WINDOW_S = 0.5
"""Shortest measured window: RAPL counters update about every millisecond, NVML's every few tens."""


def timing_pass(
    make_controller: Callable[[], object],
    observations: list[np.ndarray],
    meter=None,
    idle_w: float | None = None,
) -> list[dict]:
    """Latency (and, with a meter, energy) per inference for each episode's observations (T, OBS_DIM).

    ``idle_w``: the meter's idle power (None: measured here first).

    Returns one dict per episode: ``latency_ms_per_inference``, and with a meter ``energy_j_per_inference``,
    ``dynamic_energy_j_per_inference``, ``static_energy_j_per_inference`` and ``energy_source``.
    """
    from neuroflyer.apps.report.meters import idle_power_w, measure

    controller = make_controller()
    if observations:
        controller.reset()
        for obs in observations[0][:WARMUP_CALLS]:
            controller(obs[None])
    if meter is not None and idle_w is None:
        idle_w = idle_power_w(meter)
    out = []
    for episode_obs in observations:
        rows = [obs[None] for obs in episode_obs]
        elapsed = _timed_pass(controller, rows)
        perf = {"latency_ms_per_inference": 1e3 * elapsed / max(len(rows), 1)}
        if meter is not None and rows:
            reps = max(1, math.ceil(MIN_METER_WINDOW_S / max(elapsed, 1e-6)))
            metered: list[float] = []
            m = measure(
                meter,
                lambda rows=rows, reps=reps, metered=metered: metered.extend(
                    _timed_pass(controller, rows) for _ in range(reps)
                ),
                idle_w,
            )
            n = reps * len(rows)
            # Latency from the same passes the energy was read over, so energy, latency and EDP describe one run.
            perf.update(
                latency_ms_per_inference=1e3 * sum(metered) / n,
                energy_source=f"measured:{meter.name}",
                energy_j_per_inference=m.total_j / n,
                dynamic_energy_j_per_inference=m.dynamic_j / n,
                static_energy_j_per_inference=m.static_j / n,
            )
        out.append(perf)
    return out


def _timed_pass(controller, rows: list[np.ndarray]) -> float:
    """Seconds spent inside the controller's calls over one episode (the reset is not timed)."""
    controller.reset()
    total = 0.0
    for obs in rows:
        t0 = time.perf_counter()
        controller(obs)
        total += time.perf_counter() - t0
    return total
