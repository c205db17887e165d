"""The emulator's neuron update layer by layer, over only the robots whose neurons can change: the same
integers as updating every neuron of every robot (``Emulator.step``'s stacked update), at large batch.

Per SigmaDelta neuron, with ``r = residue - act`` (``neuroflyer.netx.emulator``) and its Dense input ``i``::

    sigma' = sigma + i;  act' = max(sigma' + bias, 0);  delta = act' + r
    s = delta where |delta| >= vth, else 0;  sent = s >> 6
    r' = r - s (chip)  or  r - (sent << 6) (corrected)

Why a neuron whose input is 0 and which was updated at least once since its reset changes nothing (all sums
modulo 2**32, as int32 wraps): its sigma is unchanged, so ``act' = act``, and ``delta = act + r`` is its
residue after the last update. That residue is 0 (chip, sent), ``delta & 63`` in [0, 64) (corrected, sent), or
a delta below the threshold (not sent). Fed again: below the threshold, nothing is sent and nothing changes;
0 or at most 63 with ``|delta| >= vth`` sends ``delta >> 6 = 0``, and the chip's ``r - s`` is then the
residue 0 minus 0, the corrected ``r - (0 << 6)`` is r. Either way the state stays and the message is 0. The
bias is folded into ``act'`` from the unchanged sigma, so it adds nothing new. A robot just reset has not run
yet (``max(bias, 0)`` may differ from its act of 0), so it is updated once, input or not.

So each step updates, per layer, the robots whose Dense buffer holds anything (``Synapses.written``) and
those reset since the layer last ran, and zeros the messages the others sent last step. The input Delta
(``act = x << 6``, its input changing with ``x``) is updated for every robot, and the output Sigma only adds
its buffer where it is written.
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator_synapses import ALL

GATHER_FRACTION = 4
"""A layer is updated on gathered robots when at most 1/GATHER_FRACTION of them need it, else on all rows."""


class LayerwiseNeurons:
    """The neuron update of an ``Emulator`` layer by layer (``update``); it reads and writes its arrays.

    Args:
        emu: the emulator, whose synapses keep ``written`` (``Synapses.tracks_written``).
    """

    def __init__(self, emu) -> None:
        self._emu, self._syn = emu, emu._syn
        self.batch = emu.batch
        self._layers = []  # per Dense: (its sigma rows, its act rows or None for the Sigma, vth, bias column)
        spk, sd = emu.n_delta, 0
        for k, layer in enumerate(emu.dense):
            den = self._syn._den_rows[k]
            if k == len(emu.dense) - 1:
                self._layers.append((den, None, None, None))
                continue
            rows = slice(spk, spk + layer.n_out)
            bias = np.ascontiguousarray(emu._bias[sd : sd + layer.n_out, :1])
            self._layers.append((den, rows, np.int32(layer.vth), bias))
            spk, sd = spk + layer.n_out, sd + layer.n_out
        self.reset()

    def reset(self, cols=None) -> None:
        """Robots ``cols`` (all when None) were reset: every layer updates them at its next step."""
        n = len(self._layers)
        self.changed = [ALL] * n
        """Per layer (index in ``dense``), where the last ``update`` changed its states or left messages:
        ``ALL``, robots, or None (``LimitMonitor.check``'s ``changed``)."""
        if cols is None:
            self._stale = [ALL] * n
            self._sent = [None] * n  # per layer: where its messages may be nonzero (None, robots, ALL)
            return
        mask = np.zeros(self.batch, bool)
        mask[cols] = True
        for k, stale in enumerate(self._stale):
            if stale is None:
                self._stale[k] = mask.copy()
            elif stale is not ALL:
                stale |= mask

    def update(self) -> None:
        """This step's neuron dynamics, inputs being last step's Dense buffers."""
        emu, buf, sigma = self._emu, self._syn.buf, self._emu._sigma
        nd = emu.n_delta
        if nd:
            np.left_shift(emu._x, emu._in_shift, out=emu._act[:nd])
            self._fire(slice(0, nd))
        for k, (den, rows, vth, bias) in enumerate(self._layers):
            written = self._syn.written[k]
            cols = ALL if rows is None else self._columns(k, written)
            if cols is ALL:  # (else the gathered update adds the buffer: it is zero outside ``written``)
                if written is ALL:
                    sigma[den] += buf[den]
                elif written is not None:
                    sigma[den.start : den.stop, written] += buf[den.start : den.stop, written]
            if rows is None:
                self.changed[k] = written
                continue
            if cols is ALL:
                np.add(sigma[den], emu._bias[rows.start - nd : rows.stop - nd], out=emu._act[rows])
                np.maximum(emu._act[rows], emu._zeros[rows], out=emu._act[rows])
                self._fire(rows)
            else:
                self._clear_messages(k, rows)
                if cols.size:
                    self._fire_gathered(den, rows, cols, vth, bias)
            self._stale[k] = None
            self._sent[k] = self.changed[k] = cols if cols is ALL or cols.size else None

    def sources(self) -> list:
        """Per Dense, where its source rows may be nonzero after ``update`` (``Synapses.step``'s ``sources``):
        the first reads the input or the Delta (``ALL``), the others the layer before."""
        return [ALL, *self._sent[:-1]]

    def _columns(self, k: int, written) -> np.ndarray | str:
        """The robots layer ``k`` must update: written or stale; ALL where that is most of them."""
        stale = self._stale[k]
        if written is ALL or stale is ALL:
            return ALL
        if stale is None:
            cols = np.zeros(0, np.intp) if written is None else written
        else:
            need = stale.copy()
            if written is not None:
                need[written] = True
            cols = np.flatnonzero(need)
        return ALL if cols.size * GATHER_FRACTION > self.batch else cols

    def _clear_messages(self, k: int, rows: slice) -> None:
        sent, s_out = self._sent[k], self._emu._s_out
        if sent is ALL:
            s_out[rows] = 0
        elif sent is not None:
            s_out[rows.start : rows.stop, sent] = 0

    def _fire(self, rows: slice) -> None:
        """delta, the message and the residue of ``rows`` for every robot, their act already set."""
        emu = self._emu
        act, r, delta, s_out, exp = (
            emu._act[rows],
            emu._r[rows],
            emu._delta[rows],
            emu._s_out[rows],
            emu._state_exp[rows],
        )
        np.add(act, r, out=delta)
        s = delta
        if emu._any_vth:
            s, tmp, mask = emu._s[rows], emu._tmp[rows], emu._mask[rows]
            np.abs(delta, out=tmp)
            np.greater_equal(tmp, emu._vth[rows], out=mask, casting="unsafe")
            np.multiply(delta, mask, out=s)
        np.right_shift(s, exp, out=s_out)
        if emu.corrected:
            tmp = emu._tmp[rows]
            np.left_shift(s_out, exp, out=tmp)
            r -= tmp
        else:
            r -= s

    def _fire_gathered(
        self, den: slice, rows: slice, cols: np.ndarray, vth: np.int32, bias: np.ndarray
    ) -> None:
        """The whole update of one layer's ``rows`` for robots ``cols`` only (the same int32 operations)."""
        emu, exp = self._emu, np.int32(fp.STATE_EXP)
        sigma = emu._sigma[den].take(cols, axis=1)
        sigma += self._syn.buf[den].take(cols, axis=1)  # every robot written is among cols
        emu._sigma[den.start : den.stop, cols] = sigma
        act = sigma + bias
        np.maximum(act, np.int32(0), out=act)
        r = emu._r[rows].take(cols, axis=1)
        delta = act + r
        s = delta * (np.abs(delta) >= vth) if emu._any_vth else delta
        sent = np.right_shift(s, exp)
        r -= np.left_shift(sent, exp) if emu.corrected else s
        emu._act[rows.start : rows.stop, cols] = act
        emu._r[rows.start : rows.stop, cols] = r
        emu._s_out[rows.start : rows.stop, cols] = sent


def limit_blocks(dense: list, n_in: int, n_delta: int, in_bits: int) -> list[tuple]:
    """The emulator's stacked rows [input | messages | act | sigma] as ``LimitMonitor`` blocks, each layer's in
    the group of its index in ``dense`` (``LayerwiseNeurons.changed``); the input and a Delta's in none."""
    n_sd = sum(d.n_out for d in dense[:-1])
    n_spk = n_delta + n_sd
    msg, act, sigma = n_in, n_in + n_spk, n_in + 2 * n_spk
    blocks = [(slice(0, n_in), in_bits), (slice(msg, msg + n_delta), fp.MESSAGE_BITS)]
    blocks.append((slice(act, act + n_delta), fp.STATE_BITS))
    spk, den = n_delta, 0
    for k, d in enumerate(dense):
        if k < len(dense) - 1:
            blocks.append((slice(msg + spk, msg + spk + d.n_out), fp.MESSAGE_BITS, False, k))
            blocks.append((slice(act + spk, act + spk + d.n_out), fp.STATE_BITS, True, k))  # act = max(., 0)
            spk += d.n_out
        blocks.append((slice(sigma + den, sigma + den + d.n_out), fp.STATE_BITS, False, k))
        den += d.n_out
    return sorted(blocks, key=lambda b: b[0].start)
