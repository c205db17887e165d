"""Batched, bit-exact numpy emulator of a netx SDNN as Lava 0.10.0 runs it with ``select_tag='fixed_pt'``.

It reproduces ``PyDeltaModelFixed`` (Input block), ``PyDenseModelBitAcc`` (its one-step delay included),
``PySigmaDeltaModelFixed`` or the drift-corrected
``neuroflyer.netx.lava_models.PySigmaDeltaModelFixedCorrected``, and ``PySigmaModelFixed``, for B robots at
once. ``neuroflyer verify`` checks it against Lava.

How it stays exact and fast:

* State arrays are int32 like Lava's Vars and ports, so additions, shifts and comparisons wrap exactly as
  Lava's numpy int32 arithmetic does (int64 would differ in shifts and comparisons after an overflow; sums
  are modular either way).
* Each Dense sends the buffer it computed on the previous step, so at step t every neuron's input is already
  known when the step starts. All neuron populations are therefore updated together in one set of numpy
  calls on stacked (neurons, batch) arrays; the matmuls are one block matrix at small batch, else per layer.
* At batch <= 8 the Dense step is event-driven like the chip: only the weight rows of neurons that sent a
  message are gathered and summed in int32 (Lava's own arithmetic), and a step after a silent one with an
  unchanged input is skipped outright (every state would come out unchanged). A test checks these paths
  against the dense ones and against Lava.
* At larger batch the matmuls run in float64 BLAS. That is exact: |weight| <= 2**8, |message| < 2**31 (int32) and fan-in
  <= 2**13 keep every partial sum an integer below 2**52 < 2**53, where float64 represents all integers. The
  float result is converted to int64 (exact) and then to int32, which wraps modulo 2**32 exactly as Lava's
  int32 ``dot`` does (modular addition does not depend on the order of the sum). Wider layers fall back to
  int64 matmuls.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import SdnnMetadata, read_metadata
from neuroflyer.netx.network import DELTA, SIGMA, SIGMA_DELTA, NetxNetwork, load_network, require_shape

MAX_FLOAT_FAN_IN = 1 << 13
"""Largest fan-in whose float64 matmul is provably exact (see the module docstring)."""
SPARSE_MAX_BATCH = 8
"""Up to this batch the Dense step multiplies only the rows that sent a message (the union over robots)."""
COUNT_CHUNK = 32
"""Steps of nonzero-message masks kept before they are summed (one cheap numpy call per step)."""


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


class Emulator:
    """B copies of a netx SDNN stepped in lockstep.

    Args:
        net: the network (``load_network``).
        batch: number of independent robots.
        corrected: emulate the drift-corrected SigmaDelta model (default) or lava 0.10.0's stock one.
        meta: the project's metadata; needed only by ``act``.
        track_peaks: record the largest |state| and |message| per layer (for the conversion report).
        counting: accumulate message and synaptic-operation counts (two numpy calls per step).
    """

    def __init__(
        self,
        net: NetxNetwork,
        batch: int = 1,
        corrected: bool = True,
        meta: SdnnMetadata | None = None,
        track_peaks: bool = False,
        counting: bool = True,
    ) -> None:
        layers = net.layers
        if any(layer.neuron == SIGMA for layer in layers[:-1]) or layers[-1].neuron != SIGMA:
            raise NetxError(f"{net.path}: the emulator needs exactly one Sigma layer, the last")
        if any(layer.neuron == DELTA for layer in layers[1:]):
            raise NetxError(f"{net.path}: an Input (Delta) block is only supported as the first layer")
        self.net, self.batch, self.corrected, self.meta = net, int(batch), bool(corrected), meta
        self.track_peaks, self.counting = track_peaks, counting
        self.has_delta = layers[0].neuron == DELTA
        self.dense = [layer for layer in layers if layer.neuron != DELTA]
        self.spiking = [layer for layer in layers if layer.neuron != SIGMA]
        self.n_delta = layers[0].n_out if self.has_delta else 0
        self.n_sd = sum(layer.n_out for layer in layers if layer.neuron == SIGMA_DELTA)
        self.n_in, self.n_out = net.n_in, net.n_out
        n_spk, n_den, b = self.n_delta + self.n_sd, self.n_sd + self.n_out, self.batch

        # Per-row parameters, as (rows, 1) columns that broadcast over the batch.
        self._vth = np.concatenate([np.full(layer.n_out, layer.vth, np.int32) for layer in self.spiking])[
            :, None
        ]
        biases = [layer.bias for layer in layers if layer.neuron == SIGMA_DELTA]
        self._bias = (np.concatenate(biases) if biases else np.zeros(0, np.int32)).astype(np.int32)[:, None]
        rshift = np.concatenate([np.full(d.n_out, max(-d.weight_exp, 0), np.int32) for d in self.dense])
        lshift = np.concatenate([np.full(d.n_out, max(d.weight_exp, 0), np.int32) for d in self.dense])
        self._rshift = rshift[:, None] if rshift.any() else None
        self._lshift = lshift[:, None] if lshift.any() else None

        # Row ranges: spiking rows [Delta | SD layers], dense rows [SD layers | Sigma], each Dense's source.
        self._den_rows, self._src_rows, self._weights = [], [], []
        spk_start = self.n_delta if self.has_delta else None
        den_start = 0
        for k, d in enumerate(self.dense):
            self._den_rows.append(slice(den_start, den_start + d.n_out))
            if k == 0:
                self._src_rows.append(slice(0, self.n_delta) if self.has_delta else None)
            else:
                prev = self.dense[k - 1]
                self._src_rows.append(slice(spk_start, spk_start + prev.n_out))
                spk_start += prev.n_out
            den_start += d.n_out
            exact = d.n_in <= MAX_FLOAT_FAN_IN
            self._weights.append(d.weight.astype(np.float64 if exact else np.int64))
        self._float_ok = all(w.dtype == np.float64 for w in self._weights)

        # One matmul over all layers (block matrix, zeros elsewhere) beats several small calls at small batch.
        self._fused = None
        if self.has_delta and self._float_ok and n_spk <= MAX_FLOAT_FAN_IN and self.batch <= 64:
            if n_den * n_spk <= 4 * sum(d.n_in * d.n_out for d in self.dense):
                fused = np.zeros((n_den, n_spk))
                for k in range(len(self.dense)):
                    fused[self._den_rows[k], self._src_rows[k]] = self._weights[k]
                self._fused = fused
        # Few robots send few messages (a few per step): gathering the weight rows of the neurons that sent
        # beats any dense matmul, and a silent step needs none at all. Exact for the same reason as above.
        self._sparse = self._fused is not None and self.batch <= SPARSE_MAX_BATCH
        # In int32, as Lava computes it: numpy's int32 dot wraps the same way whichever rows take part, since
        # modular sums do not depend on the order or width of the partial sums.
        self._fused_t = np.ascontiguousarray(self._fused.T).astype(np.int32) if self._sparse else None
        self._acc_t = np.zeros((b, n_den), np.int32)

        i32 = np.int32
        self._x = np.zeros((self.n_in, b), i32)
        self._act = np.zeros((n_spk, b), i32)
        # r = residue - act folds Lava's two states into one: delta = act_new + r, and then r -= what was sent
        # (residue' - act_new = delta - sent - act_new = r - sent).
        self._r = np.zeros((n_spk, b), i32)
        self._delta = np.zeros((n_spk, b), i32)
        self._tmp = np.zeros((n_spk, b), i32)
        self._mask = np.zeros(
            (n_spk, b), i32
        )  # int32, not bool: int32 * int32 is much faster than int32 * bool
        self._s = np.zeros((n_spk, b), i32)
        self._s_out = np.zeros((n_spk, b), i32)
        self._s_f = np.zeros((n_spk, b), np.float64)
        self._x_f = np.zeros((self.n_in, b), np.float64)
        self._sigma = np.zeros((n_den, b), i32)
        self._buf = np.zeros((n_den, b), i32)
        self._acc_f = np.zeros((n_den, b), np.float64)
        self._acc_i = np.zeros((n_den, b), np.int64)
        self._y = self._sigma[self.n_sd :]
        self._buf_flat, self._s_out_flat = self._buf.reshape(-1), self._s_out.reshape(-1)
        self._tmp_den = np.zeros(n_den, i32)
        self._any_vth = bool(self._vth.any())
        # Counting: each step writes its nonzero mask into the next slot; full chunks are summed at once.
        self._nonzero = np.zeros((COUNT_CHUNK, n_spk, b), bool)
        self._zeros = np.zeros((n_spk, b), i32)  # comparing with an array skips numpy's slow scalar path
        # Constants as full arrays of the operands' shape, for the same reason: broadcasting a scalar or a
        # column costs numpy ~0.4 us per call, more than the arithmetic at small batch.
        self._state_exp = np.full((n_spk, b), fp.STATE_EXP, i32)
        self._in_shift = np.full((self.n_delta, b), fp.SPIKE_EXP + fp.STATE_EXP, i32)
        self._vth = np.ascontiguousarray(np.broadcast_to(self._vth, (n_spk, b)))
        if self._rshift is not None:
            self._rshift = np.ascontiguousarray(np.broadcast_to(self._rshift, (n_den, b)))
        if self._lshift is not None:
            self._lshift = np.ascontiguousarray(np.broadcast_to(self._lshift, (n_den, b)))
        self._row_counts = np.zeros((n_spk, b), np.int64)
        self._x_counts = np.zeros((self.n_in, b), np.int64)
        self.reset()

    @classmethod
    def from_file(cls, path: str | Path, batch: int = 1, corrected: bool = True, **kwargs) -> Emulator:
        """Load a netx file (with or without the project's metadata) into an emulator; kwargs as the class.

        A file with metadata must have the shape the metadata declares (it is what ``act`` feeds it).
        """
        net, meta = load_network(path), read_metadata(path)
        if meta is not None:
            require_shape(net, meta.obs_dim, meta.action_dim)
        return cls(net, batch, corrected, meta, **kwargs)

    def reset(self, rows: np.ndarray | list[int] | None = None) -> None:
        """Zero the network state, as a freshly built Lava network starts.

        Args:
            rows: batch indices (or a boolean mask of length B) of the robots to reset, e.g. those whose
                episode just ended; None resets all of them and the counts.
        """
        self._quiet, self._last_x = False, None
        if rows is not None:
            cols = np.asarray(rows)
            for arr in (self._act, self._r, self._sigma, self._buf):
                arr[:, cols] = 0
            self._sigma[: self.n_sd, cols] = self._bias
            return
        for arr in (
            self._act,
            self._r,
            self._sigma,
            self._buf,
            self._row_counts,
            self._x_counts,
            self._nonzero,
        ):
            arr.fill(0)
        self._slot = 0
        # SigmaDelta rows hold sigma + bias: one add less per step, same act (int32 sums are modular).
        self._sigma[: self.n_sd] += self._bias
        self._steps = 0
        self._peak_state = np.zeros(len(self.net.layers), np.int64)
        self._peak_message = np.zeros(len(self.net.layers), np.int64)
        self.saturated = 0
        """Observation entries ``act`` saturated at the input limit since the last full reset."""

    def step(self, x_int: np.ndarray) -> np.ndarray:
        """One Lava time step.

        Args:
            x_int: (B, n_in) integers: for a Delta input layer its ``a_in`` (x * 2**6), else the first Dense's
                input spikes. Cast to int32 like Lava's int32 source.

        Returns:
            (B, n_out) int32 output of the final Sigma at this step (a new array).
        """
        x = np.asarray(x_int)
        key = (x.dtype, x.shape, x.tobytes())
        if self._quiet and key == self._last_x:
            # Nothing was sent last step and the input is unchanged: every state would come out as it is, so
            # the step is a no-op (typical while an observation is held). Lava does the same work regardless.
            self._steps += 1
            return self._y.T.copy()
        self._last_x = key
        x_t = x.T
        nd, nsd = self.n_delta, self.n_sd
        act, delta, s, s_out = self._act, self._delta, self._s, self._s_out
        # Neuron dynamics of every population at once; inputs are last step's Dense buffers.
        self._sigma += self._buf
        if self.has_delta:
            # Casting to int32 after the shift wraps the same as Lava's int32 source then int32 shift would.
            np.left_shift(x_t, self._in_shift, out=act[:nd], casting="unsafe")
        else:
            np.copyto(self._x, x_t, casting="unsafe")
        if nsd:
            np.maximum(self._sigma[:nsd], self._zeros[:nsd], out=act[nd:])  # rows hold sigma + bias (reset)
        np.add(act, self._r, out=delta)  # = act_new - act + residue
        if self._any_vth:
            np.abs(delta, out=self._tmp)
            np.greater_equal(self._tmp, self._vth, out=self._mask, casting="unsafe")
            np.multiply(delta, self._mask, out=s)
        else:
            s = delta  # |delta| >= 0 always holds
        np.right_shift(s, self._state_exp, out=s_out)
        if self.corrected:
            # The bits dropped by >> state_exp were never sent, so they stay in the residue (lava PR #875).
            np.left_shift(s_out, self._state_exp, out=self._tmp)
            self._r -= self._tmp
        else:
            self._r -= s
        if self.track_peaks:
            self._record_peaks()
        sent = self._nonzero[self._slot]
        if self.counting or self._sparse:
            np.not_equal(s_out, self._zeros, out=sent)
        if self.counting:
            self._slot += 1
            if self._slot == COUNT_CHUNK:
                self._flush_counts()
            if not self.has_delta:
                self._x_counts += self._x != 0
        if self._sparse:
            self._sparse_dense_step(sent)
        else:
            self._dense_step()
        self._steps += 1
        return self._y.T.copy()

    def run(self, x_seq: np.ndarray) -> np.ndarray:
        """Step through (T, B, n_in) or (T, n_in) inputs; outputs are (T, B, n_out) or (T, n_out)."""
        x_seq = np.asarray(x_seq)
        squeeze = x_seq.ndim == 2
        if squeeze:
            x_seq = x_seq[:, None, :]
        out = np.stack([self.step(x) for x in x_seq])
        return out[:, 0] if squeeze else out

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One control step: quantize, ``steps_per_control`` Lava steps with the observation held, dequantize.

        Matches the project's timing contract: the action is the one decoded from the output at the control
        step's last Lava step. State carries over between calls.

        Args:
            obs: (B, obs_dim) float scaled observations.

        Returns:
            (B, action_dim) float actions in [-1, 1].
        """
        if self.meta is None:
            raise NetxError(f"{self.net.path}: no neuroflyer metadata, so observations cannot be quantized")
        x_int, n_sat = fp.quantize_observation(obs, self.meta)
        self.saturated += n_sat
        for _ in range(self.meta.steps_per_control):
            y = self.step(x_int)
        return fp.dequantize_action(y, self.meta)

    def counts(self) -> Counts:
        """Messages and synaptic operations per layer per inference since the last ``reset``.

        The output Sigma sends its whole state every step, so its messages are ``n_out`` per inference.
        """
        self._flush_counts()
        n = max(self._steps * self.batch, 1)
        names = _layer_names(self.net)
        rows = self._row_counts.sum(axis=1)
        nnz, start = [], 0
        for layer in self.spiking:
            nnz.append(rows[start : start + layer.n_out].sum())
            start += layer.n_out
        messages = np.array([*nnz, self._steps * self.batch * self.n_out], dtype=np.float64) / n
        src = nnz if self.has_delta else [self._x_counts.sum(), *nnz]
        dense_macs, synops = np.zeros(len(names)), np.zeros(len(names))
        first = 1 if self.has_delta else 0
        for k, d in enumerate(self.dense):
            dense_macs[first + k] = d.n_in * d.n_out
            synops[first + k] = src[k] * d.n_out / n
        return Counts(names, messages, synops, dense_macs, self._steps * self.batch)

    def peaks(self) -> dict[str, np.ndarray]:
        """Largest |state| (act, and sigma for SigmaDelta/Sigma) and |message| per layer, as floats."""
        return {
            "state": self._peak_state / float(1 << fp.OUTPUT_EXP),
            "message": self._peak_message / float(1 << fp.MESSAGE_EXP),
        }

    def _flush_counts(self) -> None:
        self._row_counts += self._nonzero[: self._slot].sum(axis=0)
        self._slot = 0

    def _sparse_dense_step(self, sent: np.ndarray) -> None:
        rows = (sent.reshape(-1) if self.batch == 1 else sent.any(axis=1)).nonzero()[0]
        self._quiet = rows.size == 0 and self.has_delta
        if rows.size == 0:
            self._buf.fill(0)
            return
        w = self._fused_t
        if self.batch == 1:
            s_flat, buf = self._s_out_flat, self._buf_flat
            if rows.size <= 2:  # one or two weight rows: adding them beats a matmul call
                np.multiply(w[rows[0]], s_flat[rows[0]], out=buf)
                if rows.size == 2:
                    np.multiply(w[rows[1]], s_flat[rows[1]], out=self._tmp_den)
                    buf += self._tmp_den
            else:
                np.dot(s_flat[rows], w[rows], out=buf)
        else:
            np.dot(self._s_out[rows].T, w[rows], out=self._acc_t)
            np.copyto(self._buf, self._acc_t.T)
        self._shift()

    def _wrap_and_shift(self) -> None:
        np.copyto(self._buf, self._acc_i, casting="unsafe")  # int64 -> int32 wraps like Lava's int32 dot
        self._shift()

    def _shift(self) -> None:
        if self._lshift is not None:
            np.left_shift(self._buf, self._lshift, out=self._buf)
        if self._rshift is not None:
            np.right_shift(self._buf, self._rshift, out=self._buf)

    def _dense_step(self) -> None:
        # Each Dense computes next step's buffer from this step's spikes (Lava sends a_buff before receiving).
        if self.has_delta or len(self.dense) > 1:
            np.copyto(self._s_f, self._s_out)
        if self._fused is not None:
            np.dot(self._fused, self._s_f, out=self._acc_f)
        else:
            for k, d in enumerate(self.dense):
                src_rows = self._src_rows[k]
                if src_rows is None:
                    np.copyto(self._x_f, self._x)
                    src = self._x_f
                else:
                    src = self._s_f[src_rows]
                if not d.graded_input:
                    src = (src != 0).astype(np.float64)
                rows = self._den_rows[k]
                if self._weights[k].dtype == np.float64:
                    np.matmul(self._weights[k], src, out=self._acc_f[rows])
                else:
                    self._acc_i[rows] = self._weights[k] @ src.astype(np.int64)
        if self._float_ok:
            np.copyto(self._acc_i, self._acc_f, casting="unsafe")
        else:
            for k, w in enumerate(self._weights):
                if w.dtype == np.float64:
                    rows = self._den_rows[k]
                    np.copyto(self._acc_i[rows], self._acc_f[rows], casting="unsafe")
        self._wrap_and_shift()

    def _record_peaks(self) -> None:
        start_spk, den, last = 0, 0, len(self.net.layers) - 1
        for i, layer in enumerate(self.spiking):
            rows = slice(start_spk, start_spk + layer.n_out)
            state = np.abs(self._act[rows].astype(np.int64)).max(initial=0)
            if layer.neuron == SIGMA_DELTA:
                state = max(
                    state, np.abs(self._sigma[den : den + layer.n_out].astype(np.int64)).max(initial=0)
                )
                den += layer.n_out
            self._peak_state[i] = max(self._peak_state[i], state)
            msg = np.abs(self._s_out[rows].astype(np.int64)).max(initial=0)
            self._peak_message[i] = max(self._peak_message[i], msg)
            start_spk += layer.n_out
        self._peak_state[last] = max(self._peak_state[last], np.abs(self._y.astype(np.int64)).max(initial=0))


def _layer_names(net: NetxNetwork) -> list[str]:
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
