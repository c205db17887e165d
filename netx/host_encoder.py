"""The host's Delta encoder for B robots, in place: ``fixed_point.delta_encode`` on preallocated int32 arrays.

Per call, with ``a = q << 12`` and the state (act, residue) of the previous call (zero after ``reset``)::

    delta    = a - act + residue
    s        = delta where |delta| >= vth, else 0
    m        = s >> 6;  sent = clip(m, -2**(b-1), 2**(b-1) - 1)    # b = message_bits
    residue' = delta - s + ((m - sent) << 6);  act' = a

Why int32 is exact here (``fixed_point.delta_encode`` computes in int64): the codec clips q to
|q| <= ``INPUT_INT_LIMIT`` (2047), so |a|, |act| < 2**23 and |a - act| < 2**24; vth < 2**23 (``VTH_MANT_MAX``). A
residue is either below vth (nothing sent) or what a saturated message left: of its delta's sign and no larger
(sent has m's sign and |sent| <= |m|). Over a run of saturated steps of one sign it therefore gathers at most
the a-differences of the run, a telescoping sum below 2**24, on top of what it entered with (below vth, or of
the other sign): |residue| < 2**23 + 2**24 and |delta| < 2**26, for any width of 1 to 24 bits. Other settings
go to ``fixed_point.delta_encode`` (``host_encoder``).
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx import fixed_point as fp

MAX_FAST_VTH = 1 << (fp.STATE_BITS - 1)
"""The in-place encoder takes thresholds below 2**23 (every vThMant a file may hold)."""


def host_encoder(shape: tuple[int, ...], vth: int, message_bits: int) -> HostEncoder | ReferenceEncoder:
    """The in-place encoder where it is provably exact (``HostEncoder.exact_for``), else the reference."""
    if HostEncoder.exact_for(vth, message_bits):
        return HostEncoder(shape, vth, message_bits)
    return ReferenceEncoder(shape, vth, message_bits)


class HostEncoder:
    """The Delta encoder's state and scratch arrays for observations of one shape (B, n).

    Args:
        shape: (B, n), the quantized observations' shape.
        vth: the threshold in state units (vThMant << 12), 0 <= vth < 2**23.
        message_bits: width of a message, 1 to 24 (Loihi 2's: 16).
    """

    def __init__(self, shape: tuple[int, ...], vth: int, message_bits: int = fp.MESSAGE_BITS) -> None:
        if not self.exact_for(vth, message_bits):
            raise ValueError(f"the in-place host encoder takes 0 <= vth < 2**23 and 1 to 24 bits, got {vth}")
        i32 = np.int32
        self.act = np.zeros(shape, i32)
        self.residue = np.zeros(shape, i32)
        self.silence = np.zeros(shape, i32)
        """All zeros: what the encoder sends where a held observation leaves it nothing (never written)."""
        self._a, self._delta, self._tmp, self._mask = (np.zeros(shape, i32) for _ in range(4))
        self._s, self._message, self._sent = (np.zeros(shape, i32) for _ in range(3))
        self._vth = np.full(shape, vth, i32)
        self._state_shift = np.full(shape, fp.STATE_SHIFT, i32)
        self._state_exp = np.full(shape, fp.STATE_EXP, i32)
        self._low, self._high = -(1 << (message_bits - 1)), (1 << (message_bits - 1)) - 1
        self._fits = 1 << (message_bits - 1 + fp.STATE_EXP)
        self._held = np.zeros(shape, i32)  # encode_again's messages: zero but on the rows it last wrote
        self._held_rows = self._saturated = np.zeros(0, np.intp)

    @staticmethod
    def exact_for(vth: int, message_bits: int) -> bool:
        """Whether the int32 arithmetic is provably exact for these settings (the module docstring)."""
        return 0 <= int(vth) < MAX_FAST_VTH and 1 <= int(message_bits) <= fp.STATE_BITS

    def reset(self) -> None:
        """The state of a fresh encoder (zeros)."""
        self.act.fill(0)
        self.residue.fill(0)
        self._held.fill(0)
        self._held_rows = self._saturated = np.zeros(0, np.intp)

    def encode(self, q: np.ndarray) -> tuple[np.ndarray, int]:
        """Messages for int32 ``q`` (|q| <= 2047, the codec's), and how many were saturated; the state advances.

        The messages are a scratch array, overwritten by the next call: copy them to keep them.
        """
        a, delta, s, message = self._a, self._delta, self._s, self._message
        np.left_shift(q, self._state_shift, out=a)
        np.subtract(a, self.act, out=delta)
        delta += self.residue
        np.abs(delta, out=self._tmp)
        np.greater_equal(self._tmp, self._vth, out=self._mask, casting="unsafe")
        np.multiply(delta, self._mask, out=s)
        np.right_shift(s, self._state_exp, out=message)
        np.subtract(delta, s, out=self.residue)
        self._a, self.act = self.act, a  # act' = a; the old act's array is next call's scratch
        if self._tmp.max() < self._fits:  # |s| <= |delta| < 2**(b-1) << 6: every message fits b bits
            return message, 0
        sent = self._sent
        np.minimum(message, self._high, out=sent)  # np.clip's Python wrapper costs more than the arithmetic
        np.maximum(sent, self._low, out=sent)
        clipped = sent != message
        n_saturated = int(np.count_nonzero(clipped))
        self._saturated = np.flatnonzero(clipped.any(axis=1))
        np.subtract(message, sent, out=message)
        np.left_shift(message, self._state_exp, out=message)
        self.residue += message
        return sent, n_saturated

    def encode_again(self) -> tuple[np.ndarray, int]:
        """``encode(q)`` for the ``q`` of the last call, after a call that saturated: the same messages, count
        and state, computed on the rows (robots) that saturated alone.

        With the same q, ``a = act`` and ``delta`` is the residue. An entry that sent without saturating kept
        residue 0 and one that did not send kept one below vth, so neither sends nor changes; only a row with
        a saturated entry can. The messages are a scratch array (zero elsewhere), overwritten by the next call.
        """
        rows, held = self._saturated, self._held
        held[self._held_rows] = 0
        delta = self.residue[rows]
        s = delta * (np.abs(delta) >= self._vth[: len(rows)])
        message = np.right_shift(s, fp.STATE_EXP)
        sent = np.maximum(np.minimum(message, self._high), self._low)
        clipped = sent != message
        self.residue[rows] = delta - s + np.left_shift(message - sent, fp.STATE_EXP)
        held[rows] = sent
        self._held_rows, self._saturated = rows, rows[clipped.any(axis=1)]
        return held, int(np.count_nonzero(clipped))


class ReferenceEncoder:
    """``fixed_point.delta_encode`` behind ``HostEncoder``'s interface: any threshold or width (the reference
    the tests compare ``HostEncoder`` with)."""

    def __init__(self, shape: tuple[int, ...], vth: int, message_bits: int = fp.MESSAGE_BITS) -> None:
        self.act = np.zeros(shape, np.int32)
        self.residue = np.zeros(shape, np.int32)
        self.silence = np.zeros(shape, np.int32)
        self._vth, self._bits = int(vth), int(message_bits)

    def reset(self) -> None:
        self.act = np.zeros_like(self.act)
        self.residue = np.zeros_like(self.residue)

    def encode(self, q: np.ndarray) -> tuple[np.ndarray, int]:
        message, self.act, self.residue, n = fp.delta_encode(q, self.act, self.residue, self._vth, self._bits)
        return message, n
