"""The start-up ramp: the host feeds sat(obs) * min(1, t / R) over an episode's first R Lava steps.

A network starts from the zero state, so without it the first observation arrives as one step from 0 to
``input_gain * obs``: a message that must fit 16 bits (|change| < 8) in the input layer and again in each
hidden layer. That one step, not the flight, bounds the input gain and the layer scales. Spread over R steps,
each start-up message is 1/R of it, and the scales are bounded by the 24-bit states only. The ramp scales the
observation after the host's saturation ``sat`` (``fixed_point.quantize_observation``), so the first message is
at most ``obs_limit * input_gain / R`` however large the observation. It is host-side arithmetic (the
quantizer's), so the chip runs the network it always runs.

Pre-rolled (``SdnnMetadata.startup_preroll``), the R ramp steps come before the episode's first control step:
the host feeds the first observation over R extra Lava steps, and that control step's action is read after
R + K steps, so the first action already answers the whole first observation, as the ANN's does. With the ramp
inside the episode the first action answered only part of it (0.45 of the ANN's at R = 8, K = 4), which alone cost
2-3 points of orientation RMSE against the ANN's. The robot waits for those R steps at rest, before its first
action.

Every path that feeds a network applies it the same way: ``Emulator.act``, the Lava ``Quantize`` and
``MujocoEnv`` processes and the fine-tuning model, each counting Lava steps from 1 at the episode's start.
"""

from __future__ import annotations

import numpy as np


def preroll_steps(ramp_steps: int, preroll: bool) -> int:
    """Lava steps fed before an episode's first control step: the ramp's where it is pre-rolled, else 0."""
    return int(ramp_steps) if preroll else 0


def control_step_of(t: int | np.ndarray, steps_per_control: int, preroll: int = 0) -> int | np.ndarray:
    """The 0-based control step that 1-based Lava step(s) ``t`` belong to (the pre-roll's are control step 0)."""
    return np.maximum(np.asarray(t) - 1 - int(preroll), 0) // int(steps_per_control)


def ramp_factor(t: int | np.ndarray, ramp_steps: int) -> float | np.ndarray:
    """min(1, t / ramp_steps) for 1-based Lava step numbers ``t`` (1 everywhere without a ramp)."""
    if ramp_steps <= 0:
        return np.ones_like(np.asarray(t, dtype=np.float64)) if np.ndim(t) else 1.0
    f = np.minimum(1.0, np.asarray(t, dtype=np.float64) / float(ramp_steps))
    return f if np.ndim(t) else float(f)
