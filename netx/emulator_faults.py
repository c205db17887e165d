"""The emulator with a fault schedule (``neuroflyer.netx.faults``) applied: one robot, bit for bit what the SDNN
process's fault-injecting model runs in Lava (``neuroflyer.processes.sdnn_faults``), since that model steps this.

Per Lava step t of the fault clock (1-based since ``start``; a state scrub's pre-roll steps run outside it and
receive no new event), around ``Emulator.step``::

    before:  the events of step t: weight / threshold words flipped (permanent), act / sigma words flipped
             (act' = act ^ 2**b keeps residue, so r = residue - act loses the same amount), dead and stuck
             neurons marked; stuck: sigma = v - bias - buf, so this step's act_new = max(sigma + buf + bias, 0) = v;
             rewrite: weights and thresholds back to the file's
    during:  between the neurons and the Dense synapses, the messages of dead neurons and those lost at step t
             (the host's input messages included) are zeroed; the senders' residues are not told
    count:   synaptic operations = sum over Dense layers of (nonzero messages into it) * its fan-out

It wraps ``Emulator`` without changing it: a subclass whose Dense stage is a proxy (``_MaskedSynapses``) in
front of the emulator's own, rebuilt from the layers when a weight changes.
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx import faults as F
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.emulator_synapses import Synapses
from neuroflyer.netx.network import DELTA, SIGMA, Layer, NetxNetwork


class FaultyEmulator(Emulator):
    """One robot's emulator (batch 1) that applies a ``faults.Schedule``; arguments as ``Emulator``'s.

    ``start(schedule)`` begins an episode: the file's weights and thresholds, zero state, step 0.
    ``scrub()`` zeroes the state as a fresh network starts (faults stay; the fault clock goes on).
    """

    def __init__(self, net: NetxNetwork, **kwargs) -> None:
        own = [Layer(**{**vars(layer), "weight": _copy(layer.weight)}) for layer in net.layers]
        net = NetxNetwork(layers=own, path=net.path)
        kwargs.setdefault("counting", False)
        kwargs.setdefault("check_limits", False)
        super().__init__(net, batch=1, **kwargs)
        self._file_weights = [layer.weight.copy() for layer in self.dense]
        self._vth = self._vth.copy()  # a writable array of its own (the emulator's may be a broadcast view)
        self._file_vth = self._vth.copy()
        self._bias = self._bias.copy()
        self._file_bias = self._bias.copy()
        self._shifts = None  # each Dense's weight-word shift, found at the first weight flip (any file flies)
        self._spk_row, self._den_row, self._dense_of = _row_maps(self.net)
        self._syn = _MaskedSynapses(self._syn, self)
        self.start(None)

    def start(self, schedule: F.Schedule | None) -> None:
        """An episode under ``schedule`` (None: no faults)."""
        for layer, w in zip(self.dense, self._file_weights, strict=True):
            layer.weight = w.copy()
        self._rebuild()
        self._weights_changed = False
        np.copyto(self._vth, self._file_vth)
        np.copyto(self._bias, self._file_bias)
        self.reset()
        self.lava_step = 0
        """The fault clock: the flight's Lava steps since ``start``, P + K c + k (a scrub's pre-roll not counted)."""
        self.steps_run = 0
        """Lava steps run since ``start``, a scrub's pre-roll included."""
        self.extra_steps = 0
        """Steps still to run outside the fault clock (``scrub`` sets it to the pre-roll's length)."""
        self.synops = 0
        """Synaptic operations since ``start``."""
        self.schedule = schedule
        self._events = np.zeros(0, F.EVENT_DTYPE) if schedule is None else schedule.events
        self._next = 0
        self._silent = np.zeros(self._s.shape[0], bool)  # dead neurons (spiking rows)
        self._stuck: dict[int, int] = {}  # spiking row -> held activation (state units)
        self._drops: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        drops = self._events[self._events["kind"] == F.DROP]
        if drops.size:
            steps = np.unique(drops["step"])
            for t, part in zip(
                steps, np.split(drops, np.searchsorted(drops["step"], steps)[1:]), strict=True
            ):
                inp = part["layer"] == F.INPUT_LINK
                rows = np.array(
                    [
                        self._spk_row[ly] + ix
                        for ly, ix in zip(part["layer"][~inp], part["index"][~inp], strict=True)
                    ],
                    np.int64,
                )
                self._drops[int(t)] = (part["index"][inp], rows)
            self._events = self._events[self._events["kind"] != F.DROP]

    def add_bias(self, delta: np.ndarray) -> None:
        """Add ``delta`` (state units, one per SigmaDelta neuron) to the biases until the next ``start``."""
        self._bias[:, 0] += np.asarray(delta).astype(np.int32)

    def scrub(self) -> None:
        """The state scrub: every state zeroed, as at an episode's start; faults stay. The pre-roll that follows
        (P Lava steps) runs outside the fault clock, so a schedule lands on the same flight steps with or
        without scrubs."""
        self.reset()
        self.extra_steps = self.meta.codec.clock.preroll_steps if self.meta is not None else 0

    def rewrite(self) -> None:
        """The weight scrub: weights and thresholds written back from the file."""
        if self._weights_changed:  # the Dense stage is rebuilt only where a write changes something
            for layer, w in zip(self.dense, self._file_weights, strict=True):
                np.copyto(layer.weight, w)
            self._rebuild()
            self._weights_changed = False
        np.copyto(self._vth, self._file_vth)

    def step(self, x_int: np.ndarray, output: bool = True) -> np.ndarray | None:
        self.steps_run += 1
        if self.extra_steps > 0:  # a scrub's pre-roll: the fault clock waits, no new event lands
            self.extra_steps -= 1
            self._lost = None
        else:
            self.lava_step += 1
            t = self.lava_step
            ev = self._events
            while self._next < ev.size and ev["step"][self._next] <= t:
                self._apply(ev[self._next])
                self._next += 1
            self._lost = self._drops.get(t)
        self._hold_stuck()
        self._quiet = False  # a fault may have changed a state the skip would keep
        return super().step(x_int, output)

    # -------------------------------------------------------------------------------------------- events
    def _apply(self, e) -> None:
        kind, layer, index, bit = int(e["kind"]), int(e["layer"]), int(e["index"]), int(e["bit"])
        if kind == F.WEIGHT:
            d = self._dense_of[layer]
            if self._shifts is None:
                self._shifts = [F.weight_shift(dense) for dense in self.dense]
            w = self.dense[d].weight.reshape(-1)
            w[index] = F.flip_weight(w[index], bit, self._shifts[d])
            self._rebuild()
            self._weights_changed = True
        elif kind == F.THRESHOLD:
            row = self._spk_row[layer] + index
            self._vth[row] = F.flip_int(self._vth[row, 0], bit, fp.STATE_BITS)
            self._any_vth = True
        elif kind == F.ACT:
            row = self._spk_row[layer] + index
            new = int(F.flip_int(self._act[row, 0], bit, fp.STATE_BITS))
            self._r[row] -= np.int32(new - int(self._act[row, 0]))
            self._act[row] = new
        elif kind == F.SIGMA_KIND:
            row = self._den_row[layer] + index
            self._sigma[row] = F.flip_int(self._sigma[row, 0], bit, fp.STATE_BITS)
        elif kind == F.DEAD:
            self._silent[self._spk_row[layer] + index] = True
        elif kind == F.STUCK:
            self._stuck[self._spk_row[layer] + index] = int(round(float(e["value"]) * (1 << fp.OUTPUT_EXP)))
        elif kind == F.REWRITE:
            self.rewrite()

    def _hold_stuck(self) -> None:
        if not self._stuck:
            return
        buf, nd = self._syn.buf, self.n_delta
        for row, v in self._stuck.items():
            den = row - nd  # a SigmaDelta row: its sigma and bias share the row after the Delta block
            self._sigma[den] = np.int32(v) - self._bias[den] - buf[den]

    def _rebuild(self) -> None:
        syn = self._syn
        inner = syn.inner if isinstance(syn, _MaskedSynapses) else syn
        new = Synapses(self.dense, self.n_delta, self.batch)
        np.copyto(new.buf, inner.buf)
        if isinstance(syn, _MaskedSynapses):
            syn.inner = new
        else:
            self._syn = new


class _MaskedSynapses:
    """The emulator's Dense stage behind the message faults of the step (see the module docstring)."""

    def __init__(self, inner: Synapses, emu: FaultyEmulator) -> None:
        self.inner, self.emu = inner, emu
        self.sparse = inner.sparse
        # Each Dense layer's source rows in the stacked messages (None: the external input) and fan-out.
        layers, spk = emu.net.layers, emu._spk_row
        self._sources = [
            (None if i == 0 else slice(spk[i - 1], spk[i - 1] + layers[i - 1].n_out), layer.n_out)
            for i, layer in enumerate(layers)
            if layer.neuron != DELTA
        ]

    @property
    def buf(self) -> np.ndarray:
        return self.inner.buf

    def reset(self, cols=None) -> None:
        self.inner.reset(cols)

    def step(self, src: np.ndarray, sent: np.ndarray, bound: int | None = None, sources=None) -> bool:
        """``Synapses.step`` of the stacked sources ``src`` = [external input where it feeds a Dense |
        messages], after this step's dead neurons and lost messages are zeroed in place (``bound`` stays a
        bound; ``sources`` does too, but it is not passed on: the inner stage looks at every robot)."""
        emu = self.emu
        x, s_out = src[: emu._n_ext], src[emu._n_ext :]
        if emu._silent.any():
            s_out[emu._silent] = 0
        lost = getattr(emu, "_lost", None)
        if lost is not None:
            inputs, rows = lost
            if inputs.size and x.size:  # on the Delta input path the input link is the Delta layer's rows
                x[inputs] = 0
            if rows.size:
                s_out[rows] = 0
        np.not_equal(src, 0, out=sent)
        for rows, fan_out in self._sources:
            part = x if rows is None else s_out[rows]
            emu.synops += int(np.count_nonzero(part)) * fan_out
        return self.inner.step(src, sent, bound)


def _row_maps(net: NetxNetwork) -> tuple[dict, dict, dict]:
    """Per layer: its first spiking row, its first Dense-output row, and its index among the Dense layers."""
    spk, den, dense_of = {}, {}, {}
    s = d = k = 0
    for i, layer in enumerate(net.layers):
        if layer.neuron != SIGMA:
            spk[i] = s
            s += layer.n_out
        if layer.neuron != DELTA:
            den[i], dense_of[i] = d, k
            d += layer.n_out
            k += 1
    return spk, den, dense_of


def _copy(weight):
    return None if weight is None else np.array(weight, np.int32, copy=True)
