"""Fixed-point formats of the netx SDNN, and the host-side conversions in and out of them.

This is the only module that knows the exponents. The Lava quantize/dequantize processes, the emulator and the
exporter all call these functions, so a float observation becomes the same integer everywhere.

Units (lava 0.10.0 ``proc/sdn``, with netx's defaults ``spike_exp = state_exp = 6`` and slayer's scale 64):

===============================  ========================  =================================
quantity                         integer represents        Loihi 2 width
===============================  ========================  =================================
input to the Delta neuron a_in   x * 2**6                  (fed by the host)
graded spikes (messages)         x * 2**12                 16 bit signed
weights                          w * 2**6, even, in        8 bit
                                 [-256, 254]
sigma / act / vth / bias         x * 2**18                 24 bit signed
output of the final Sigma        y * 2**18                 24 bit signed (sign-extend on chip)
===============================  ========================  =================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from neuroflyer.netx.metadata import SdnnMetadata

SPIKE_EXP = 6
"""Base-2 exponent netx gives graded spikes on top of the state exponent (``Network(spike_exp=6)``)."""
STATE_EXP = 6
"""Base-2 exponent of neuron state relative to the input units; hard-coded to 6 in netx's ``hdf5.py``."""
WEIGHT_SCALE = 1 << 6
"""slayer's ``scale``: one float unit of a weight, bias or threshold is 64 integer units in the file."""
INPUT_EXP = 6
"""The input neuron's ``a_in`` carries x * 2**6 (it is shifted by spike_exp + state_exp inside Delta)."""
OUTPUT_EXP = SPIKE_EXP + STATE_EXP + INPUT_EXP
"""The final Sigma's output carries y * 2**18."""
MESSAGE_EXP = SPIKE_EXP + INPUT_EXP
"""Graded spikes carry x * 2**12."""

WEIGHT_MIN = -256
"""Smallest integer weight slayer's ``quantize_8bit`` (and netx's ``optimize_weight_bits``) allows."""
WEIGHT_MAX = 254
"""Largest integer weight; slayer quantizes in steps of 2, so weights are even."""
WEIGHT_STEP = 2
"""Integer step of exported weights and biases (slayer quantizes to 2/64 in float)."""
WEIGHT_LIMIT = WEIGHT_MAX / WEIGHT_SCALE
"""Largest float weight or hidden bias representable without clipping: 254/64 = 3.97."""

MESSAGE_BITS = 16
"""Loihi 2 graded-spike payload width used by netx for SDNN layers."""
STATE_BITS = 24
"""Loihi 2 neuron state width (sigma, act, residue)."""

MESSAGE_LIMIT = (1 << (MESSAGE_BITS - 1)) / (1 << MESSAGE_EXP)
"""Largest float change a 16-bit message carries in one step: 2**15 / 2**12 = 8."""
STATE_LIMIT = (1 << (STATE_BITS - 1)) / (1 << OUTPUT_EXP)
"""Largest float value a 24-bit state holds: 2**23 / 2**18 = 32."""
INPUT_INT_LIMIT = (1 << (STATE_BITS - 1 - SPIKE_EXP - STATE_EXP)) - 1
"""Largest |a_in| whose Delta state (a_in << 12) stays inside 24 bits: 2047, i.e. |gain * x| < 32."""


def quantize_observation(
    obs: np.ndarray, meta: SdnnMetadata | None = None, *, input_gain: float | None = None
) -> tuple[np.ndarray, int]:
    """Scaled float observations -> the integers fed into the input Delta neuron's ``a_in``.

    Computes ``round(x * input_gain * 2**6)`` and saturates at ``INPUT_INT_LIMIT``, beyond which the Delta
    neuron's 24-bit state (and Lava's int32 shift) would wrap.

    Args:
        obs: float observations, shape (..., n_in), as the torch actor sees them.
        meta: the file's metadata; supplies ``input_gain``.
        input_gain: overrides ``meta.input_gain`` (for files without metadata, or during conversion).

    Returns:
        ``(x_int, n_saturated)``: int32 array of obs's shape, and how many entries were saturated.
    """
    gain = input_gain if input_gain is not None else (meta.input_gain if meta is not None else 1.0)
    scaled = np.rint(np.asarray(obs, dtype=np.float64) * (gain * (1 << INPUT_EXP)))
    n_saturated = int(np.count_nonzero(np.abs(scaled) > INPUT_INT_LIMIT))
    return np.clip(scaled, -INPUT_INT_LIMIT, INPUT_INT_LIMIT).astype(np.int32), n_saturated


def dequantize_action(y_int: np.ndarray, meta: SdnnMetadata) -> np.ndarray:
    """Sigma output integers (y * 2**18) -> actions in [-1, 1].

    The output layer was scaled per action by ``meta.output_scale`` during conversion and carries no bias
    (netx's Sigma has none), so both are undone here on the host.

    Args:
        y_int: output integers, shape (..., n_out); on Loihi 2 sign-extend them first (``sign_extend_24``).
        meta: the file's metadata (``output_scale``, ``output_bias``).

    Returns:
        float64 actions of y_int's shape, clipped to [-1, 1] as the environment expects.
    """
    y = np.asarray(y_int, dtype=np.float64) / float(1 << OUTPUT_EXP)
    return np.clip(y / meta.output_scale + meta.output_bias, -1.0, 1.0)


def sign_extend_24(x: np.ndarray) -> np.ndarray:
    """Reinterpret the low 24 bits of Loihi 2 output words as signed integers (chip outputs are unsigned)."""
    x = np.asarray(x).astype(np.int64) & 0xFFFFFF
    return ((x ^ 0x800000) - 0x800000).astype(np.int32)
