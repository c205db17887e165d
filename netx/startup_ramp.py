"""The start-up ramp: the host feeds obs * min(1, t / R) over an episode's first R Lava steps.

A network starts from the zero state, so without it the first observation arrives as one step from 0 to
``input_gain * obs``: a message that must fit 16 bits (|change| < 8) in the input layer and again in each
hidden layer. That one step, not the flight, bounds the input gain and the layer scales. Spread over R steps,
each start-up message is 1/R of it, and the scales are bounded by the 24-bit states only. It is host-side
arithmetic (the quantizer's), so the chip runs the network it always runs.

Every path that feeds a network applies it the same way: ``Emulator.act``, the Lava ``Quantize`` process and
the fine-tuning model, each counting Lava steps from 1 at the episode's start.
"""

from __future__ import annotations

import numpy as np


def ramp_factor(t: int | np.ndarray, ramp_steps: int) -> float | np.ndarray:
    """min(1, t / ramp_steps) for 1-based Lava step numbers ``t`` (1 everywhere without a ramp)."""
    if ramp_steps <= 0:
        return np.ones_like(np.asarray(t, dtype=np.float64)) if np.ndim(t) else 1.0
    f = np.minimum(1.0, np.asarray(t, dtype=np.float64) / float(ramp_steps))
    return f if np.ndim(t) else float(f)
