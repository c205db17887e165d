"""What the emulator counts: activity per layer (messages, synaptic operations against the dense MACs) and
every value beyond Loihi 2's widths (messages beyond 16 bits, states beyond 24 bits), per robot.

Limit checks cost three numpy calls per step on one stacked array of everything checked: a value fits ``n``
signed bits exactly when ``(v + 2**(n-1)) >> n`` is 0 (an int32 sum that wraps lands outside as well). At
large batch a min/max screen per run of rows (``SCREEN_ROWS``) comes first, and a run with something out of
range is tested only on the robots whose extremes fall outside (two comparisons with the bounds, the same test);
only a step where something does not fit pays for the tally, over the robots concerned.

What is checked, and why that is everything: the input (a Delta layer's ``a_in``, as a state: ``a_in << 12``
must fit 24 bits; a Dense fed from outside, as 16-bit messages), every message sent, and every ``act`` and
``sigma``. The residue needs no check: after a step it is either below the threshold (nothing sent; ``vth``
itself fits 24 bits) or what a message left behind (0 for the chip model, < 2**6 for the corrected one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroflyer.netx.emulator_synapses import ALL
from neuroflyer.netx.network import DELTA, SIGMA, SIGMA_DELTA, NetxNetwork

COUNT_CHUNK = 32
"""Steps of nonzero-message masks kept before they are summed (one cheap numpy call per step)."""
SCREEN_MIN_BATCH = 32
"""Above this batch the limit check screens each step with min/max reductions first."""
SCREEN_ROWS = 64
"""Rows per piece of the screen: a piece with a value out of range is tested exactly, alone."""
MESSAGES = "messages_16bit"
STATES = "states_24bit"


@dataclass
class Counts:
    """Activity per layer per inference (one Lava step of the whole network for one robot)."""

    names: list[str]
    """Layer labels, e.g. ``['input', 'dense1', 'dense2', 'output']``."""
    messages: np.ndarray
    """Mean number of nonzero graded spikes each layer's neurons sent per inference."""
    synops: np.ndarray
    """Mean synaptic operations per inference of each layer's Dense: nonzero input messages x fan-out."""
    dense_macs: np.ndarray
    """Multiply-accumulates a dense (ANN) evaluation of each layer's synapse needs per inference."""
    inferences: int
    """Robot-steps the means are over."""

    @property
    def synops_fraction(self) -> float:
        """Total synaptic operations per inference relative to the dense network's MACs."""
        return float(self.synops.sum() / max(self.dense_macs.sum(), 1))


@dataclass
class LimitViolations:
    """Values beyond Loihi 2's widths since the last full reset, per layer and robot.

    The emulator computes them as Lava's CPU models do (int32, nothing wraps at 16 or 24 bits), so the run
    itself is what Lava computes; a nonzero count says Loihi 2 would have computed something else there.
    """

    names: list[str]
    """Layer labels, as ``Counts.names``."""
    messages: np.ndarray
    """(layers, B) messages beyond 16 signed bits (for a Dense fed from outside, its input messages too)."""
    states: np.ndarray
    """(layers, B) state values (per neuron and step) beyond 24 signed bits, the input's a_in << 12 included."""

    def total(self) -> np.ndarray:
        """(B,) all violations of each robot."""
        return self.messages.sum(axis=0) + self.states.sum(axis=0)

    def robot(self, b: int, layers: slice | None = None) -> dict:
        """Plain-data counts of robot ``b`` (for an Episode's ``counts``), over ``layers`` (default: all)."""
        layers = slice(None) if layers is None else layers
        names = self.names[layers]
        msgs, states = self.messages[layers, b], self.states[layers, b]
        return {
            "limit_violations": int(msgs.sum() + states.sum()),
            "limit_violations_by_layer": {
                n: {MESSAGES: int(m), STATES: int(s)} for n, m, s in zip(names, msgs, states, strict=True)
            },
        }


class LimitMonitor:
    """Counts out-of-range values in one stacked int32 array made of blocks of rows of one width each.

    Args:
        blocks: ``(rows, bits[, nonnegative[, group]])`` in order, covering the stacked array: rows whose
            values must fit ``bits`` signed bits (12 for a Delta layer's a_in, 16 for messages, 24 for states);
            ``nonnegative`` rows (a SigmaDelta's act, a ReLU's output) cannot be below the range, so the screen
            skips their minimum; ``group`` indexes ``check``'s ``changed`` (None: always screened whole).
        batch: robots (columns).
        message_rows: the rows holding this step's messages (they do not carry over a no-op step).
    """

    def __init__(self, blocks: list[tuple[slice, int]], batch: int, message_rows: slice) -> None:
        blocks = [(*b, False, None)[:4] for b in blocks]
        bits = np.concatenate([np.full(r.stop - r.start, n, np.int32) for r, n, _, _ in blocks])
        shape = (len(bits), batch)
        # The screen's pieces: each block in runs of at most SCREEN_ROWS rows, so a value out of range sends
        # only its run to the exact test.
        self._blocks = [
            (slice(start, min(start + SCREEN_ROWS, r.stop)), -(1 << (n - 1)), (1 << (n - 1)) - 1)
            for r, n, _, _ in blocks
            for start in range(r.start, r.stop, SCREEN_ROWS)
        ]
        self._nonnegative = [nn for r, _, nn, _ in blocks for _ in range(r.start, r.stop, SCREEN_ROWS)]
        self._groups = [g for r, _, _, g in blocks for _ in range(r.start, r.stop, SCREEN_ROWS)]
        # Per piece, the robots with a value out of range at the last check: None (none), robots, or ALL (unknown).
        self._dirty: list = [ALL] * len(self._blocks)
        self._all = [slice(0, len(bits))]
        self._offset = np.ascontiguousarray(np.broadcast_to((np.int32(1) << (bits - 1))[:, None], shape))
        self._shift = np.ascontiguousarray(np.broadcast_to(bits[:, None], shape))
        self._tmp = np.zeros(shape, np.int32)
        self._message_rows = message_rows
        # Few columns: the exact test is three cheap calls. Many: two reductions per block find the (rare) step
        # with anything out of range far faster, and only that step pays for the exact test.
        self._screen = batch > SCREEN_MIN_BATCH
        self.counts = np.zeros(shape, np.int64)
        """(rows, B) violations so far."""
        self._sources = message_rows.stop
        self.source_bound: int | None = None
        """After a screened ``check``: the largest |value| in the rows up to the messages' end, else None."""
        self._last_states: list[tuple] = []  # (rows, robots, their out-of-range states) of the last check

    def check(self, stacked: np.ndarray, changed: list | None = None) -> None:
        """Count this step's out-of-range values of ``stacked`` (rows, B).

        Where it screens, ``source_bound`` is then the largest |value| of the rows before the message rows'
        end (the Dense layers' sources), else None. ``changed[group]`` (None: every group is ``ALL``) says
        where each group's rows may differ from the last check: ``ALL``, an array of robots, or None (nowhere);
        a group's source rows (messages) are zero elsewhere. A piece of sources is then screened on those
        robots only (the values left out are zeros), a piece of states on those and the robots it had out of
        range at the last check (the values left out are unchanged and were in range).
        """
        last = []
        if not self._screen:
            tmp = self._tmp
            np.add(stacked, self._offset, out=tmp)
            np.right_shift(tmp, self._shift, out=tmp)
            if np.count_nonzero(tmp):
                # Only the robots with something out of range (few, where any) are tallied.
                cols = np.flatnonzero(tmp.any(axis=0))
                self._tally(last, slice(0, len(tmp)), cols, tmp[:, cols] != 0)
            self._last_states = last
            return
        bound = 0
        for i, (rows, lo, hi) in enumerate(self._blocks):
            group, source, dirty = self._groups[i], rows.stop <= self._sources, self._dirty[i]
            cols = ALL if changed is None or group is None else changed[group]
            if cols is not ALL and (source or dirty is not ALL):
                if not source and dirty is not None:  # the robots out of range last time are tested again
                    cols = dirty if cols is None else np.union1d(cols, dirty)
                if cols is None:
                    continue
                piece = stacked[rows].take(cols, axis=1)
            else:
                cols, piece = None, stacked[rows]
            a, b = 0 if self._nonnegative[i] else int(piece.min()), int(piece.max())
            if source:
                bound = max(bound, -a, b)
            if lo <= a <= b <= hi:
                self._dirty[i] = None
                continue
            # The robots with a value out of range, from each robot's extremes; the test itself on them alone.
            out = np.flatnonzero((piece.min(axis=0) < lo) | (piece.max(axis=0) > hi))
            values = piece[:, out]
            self._dirty[i] = out if cols is None else cols[out]
            self._tally(last, rows, self._dirty[i], (values < lo) | (values > hi))
        self.source_bound = bound
        self._last_states = last

    def _tally(self, last: list, rows: slice, cols: np.ndarray, bad: np.ndarray) -> None:
        """Count ``bad`` (rows, cols) and keep its states (not its messages) for ``repeat_states``."""
        counts = self.counts[rows]
        counts[:, cols] += bad
        m = self._message_rows
        bad[max(m.start - rows.start, 0) : max(m.stop - rows.start, 0)] = False  # messages do not repeat
        if bad.any():
            last.append((rows, cols, bad))

    def repeat_states(self) -> None:
        """A step that changed no state (the emulator's no-op step): its states are counted again."""
        for rows, cols, bad in self._last_states:
            counts = self.counts[rows]
            counts[:, cols] += bad

    def reset(self, cols=None) -> None:
        """Zero the counts of robots ``cols`` (all when None)."""
        if cols is None:
            self.counts.fill(0)
            self._last_states = []
            self._dirty = [ALL] * len(self._blocks)
        else:
            self.counts[:, cols] = 0
            reset = np.zeros(self.counts.shape[1], bool)
            reset[cols] = True
            for _, last_cols, bad in self._last_states:
                bad[:, reset[last_cols]] = False


def layer_names(net: NetxNetwork) -> list[str]:
    """``input``, ``dense1``, ... ``output``: the labels of every count."""
    names, k = [], 0
    for layer in net.layers:
        if layer.neuron == DELTA:
            names.append("input")
        elif layer.neuron == SIGMA:
            names.append("output")
        else:
            k += 1
            names.append(f"dense{k}")
    return names


def limit_violations(net: NetxNetwork, counts: np.ndarray, n_in: int, n_spk: int) -> LimitViolations:
    """The per-layer tally of a ``LimitMonitor``'s ``counts`` over the emulator's stacked rows
    [input (n_in) | messages (n_spk) | act (n_spk) | sigma]."""
    x_rows, msg = counts[:n_in], counts[n_in : n_in + n_spk]
    act, sigma = counts[n_in + n_spk : n_in + 2 * n_spk], counts[n_in + 2 * n_spk :]
    names = layer_names(net)
    messages = np.zeros((len(names), counts.shape[1]), np.int64)
    states = np.zeros_like(messages)
    spk, den = 0, 0
    for i, layer in enumerate(net.layers):
        rows = slice(spk, spk + layer.n_out)
        if layer.neuron == DELTA:  # its act is a_in << 12, which the 12-bit input rows already check
            states[i] = x_rows.sum(axis=0)
            messages[i] = msg[rows].sum(axis=0)
            spk += layer.n_out
            continue
        if i == 0:  # a Dense fed from outside: its input messages
            messages[i] += x_rows.sum(axis=0)
        states[i] += sigma[den : den + layer.n_out].sum(axis=0)
        den += layer.n_out
        if layer.neuron == SIGMA_DELTA:
            states[i] += act[rows].sum(axis=0)
            messages[i] += msg[rows].sum(axis=0)
            spk += layer.n_out
    return LimitViolations(names, messages, states)
