"""Fixed-point formats of the netx SDNN, Loihi 2's widths, and the host-side conversions in and out of them.

This is the only module that knows the exponents and the limits. The Lava quantize/dequantize processes, the
emulator, the rescaling, the report and the exporter all use it, so a float observation becomes the same integer
everywhere and slayer's 8-bit weight rounding is written once (``quantize_8bit``).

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

import functools

import numpy as np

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
STATE_SHIFT = SPIKE_EXP + STATE_EXP
"""File integers (thresholds, biases, the Delta input) become state units by this left shift."""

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
"""Loihi 2 neuron state width (sigma, act, residue, vth)."""
MESSAGE_INT_LIMIT = 1 << (MESSAGE_BITS - 1)
"""A message fits 16 signed bits when -2**15 <= m < 2**15."""
STATE_INT_LIMIT = 1 << (STATE_BITS - 1)
"""A state fits 24 signed bits when -2**23 <= s < 2**23."""

MESSAGE_LIMIT = MESSAGE_INT_LIMIT / (1 << MESSAGE_EXP)
"""Largest float change a 16-bit message carries in one step: 2**15 / 2**12 = 8."""
STATE_LIMIT = STATE_INT_LIMIT / (1 << OUTPUT_EXP)
"""Largest float value a 24-bit state holds: 2**23 / 2**18 = 32."""
SHIFTED_INT_MAX = (STATE_INT_LIMIT - 1) >> STATE_SHIFT
"""Largest file integer (a_in, vThMant, bias) that still fits the 24-bit state once shifted by 12: 2047."""
INPUT_INT_LIMIT = SHIFTED_INT_MAX
"""Largest |a_in| whose Delta state (a_in << 12) stays inside 24 bits: 2047, i.e. |gain * x| < 32."""
VTH_MANT_MAX = SHIFTED_INT_MAX
"""Largest vThMant whose threshold (vThMant << 12) fits the 24-bit state: 2047, a threshold just under 32."""


def weight_integers(x: np.ndarray) -> np.ndarray:
    """Float weights or biases in file units as slayer rounds them, before its clamp: x * 64 to an even integer.

    Values outside [WEIGHT_MIN, WEIGHT_MAX] here are the ones ``quantize_8bit`` clips.
    """
    return np.round(np.asarray(x, dtype=np.float64) * (WEIGHT_SCALE / WEIGHT_STEP)) * WEIGHT_STEP


def quantize_8bit(x: np.ndarray, descale: bool = False) -> np.ndarray:
    """slayer's 8-bit weight quantization (``slayer.neuron.base.Neuron.quantize_8bit``, the synapse pre-hook
    of its sigma-delta blocks, with ``w_scale`` 64), in numpy.

    Rounds to steps of 2/64 and clamps to [-256, 254] / 64. With ``descale`` the result is in file units (the
    integers slayer's ``export_hdf5`` writes), else in float units. The one copy of this rounding in the
    project; a test checks it against slayer's.
    """
    q = np.clip(weight_integers(x), WEIGHT_MIN, WEIGHT_MAX)
    return q if descale else q / WEIGHT_SCALE


def clip_fraction(x: np.ndarray) -> float:
    """Fraction of the entries of ``x`` that ``quantize_8bit`` clips to the 8-bit range."""
    q = weight_integers(x)
    return float(np.mean((q > WEIGHT_MAX) | (q < WEIGHT_MIN))) if q.size else 0.0


def saturation_point(input_gain: float) -> float:
    """Largest |obs| the input neuron takes at ``input_gain`` without saturating its 12-bit a_in: 2047 / (64 c)."""
    return INPUT_INT_LIMIT / ((1 << INPUT_EXP) * input_gain)


def delta_encode(
    q: np.ndarray, act: np.ndarray, residue: np.ndarray, vth: int, message_bits: int = MESSAGE_BITS
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The Input block's Delta neuron run on the host (lava 0.10.0's ``PyDeltaModelFixed``), with 16-bit messages.

    ``a = q << 12``; ``delta = a - act + residue``; ``s = delta`` where ``|delta| >= vth``, else 0; the message
    is ``s >> 6``. A message that does not fit ``message_bits`` (16) signed bits is saturated there, and what
    it could not carry stays in the residue to be sent on later steps: the chip's 16-bit input port could not
    carry it, and nothing is dropped. Without saturation this is exactly the stock model.

    Args:
        q: the quantized observation (``netx.host.HostCodec.encode``).
        act, residue: the encoder's state (int32, state units), as returned by the previous call.
        vth: the threshold in state units (vThMant << 12).
        message_bits: width of a message.

    Returns:
        ``(message, act, residue, n_saturated)``: int32 messages (x * 2**12), the new state, and how many
        messages were saturated.
    """
    a = np.left_shift(np.asarray(q, np.int64), STATE_SHIFT)
    delta = a - act + residue
    s = np.where(np.abs(delta) >= vth, delta, 0)
    message = np.right_shift(s, STATE_EXP)
    limit = 1 << (int(message_bits) - 1)
    sent = np.clip(message, -limit, limit - 1)
    n_saturated = int(np.count_nonzero(sent != message))
    new_residue = delta - s + np.left_shift(message - sent, STATE_EXP)
    return sent.astype(np.int32), a.astype(np.int32), new_residue.astype(np.int32), n_saturated


def output_to_float(y_int: np.ndarray, chip_words: bool = False) -> np.ndarray:
    """The final Sigma's output integers (y * 2**18) as float y.

    Args:
        y_int: output integers, shape (..., n_out).
        chip_words: the integers are Loihi 2's output words (unsigned 24 bit): sign-extend them first. That is
            lava-dl's ``netx.modules.Dequantize(exp, num_raw_bits=24)``, so it is lava-dl's code that runs.
    """
    if chip_words:
        return chip_dequantizer()(np.asarray(y_int))
    return np.asarray(y_int, dtype=np.float64) / float(1 << OUTPUT_EXP)


@functools.cache
def chip_dequantizer():
    """lava-dl's ``netx.modules.Dequantize`` for Loihi 2's 24-bit output words (sign extension, then / 2**18).

    One instance per process (each registers an ``atexit`` handler); it holds no state between calls.
    """
    from neuroflyer.compat import lava_dl

    return lava_dl.import_netx().modules.Dequantize(exp=OUTPUT_EXP, num_raw_bits=STATE_BITS)


def threshold_mant(threshold: float, what: str = "threshold") -> int:
    """vThMant slayer exports for a float threshold (floor to 1/64, as ``Neuron.v_th_mant``).

    Raises:
        NetxError: not a number, negative, or too large for the 24-bit state (vThMant << 12 < 2**23).
    """
    from neuroflyer.netx.errors import NetxError

    ok = isinstance(threshold, int | float | np.integer | np.floating) and not isinstance(threshold, bool)
    if not ok or not np.isfinite(threshold) or threshold < 0:
        raise NetxError(f"{what} must be a finite number >= 0, got {threshold!r}")
    mant = int(threshold * WEIGHT_SCALE)
    if mant > VTH_MANT_MAX:
        raise NetxError(
            f"{what} {threshold:g} needs vThMant {mant}, beyond the {VTH_MANT_MAX} a 24-bit state holds "
            f"(thresholds must be below {(VTH_MANT_MAX + 1) / WEIGHT_SCALE:g})"
        )
    return mant
