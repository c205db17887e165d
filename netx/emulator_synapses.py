"""The Dense synapses of the emulator: every layer's weighted sum of last step's messages, exactly as Lava's
``PyDenseModelBitAcc`` computes it, for B robots at once.

Each Dense sends the buffer it computed on the previous step, so this step's messages only fill next step's
buffer (``buf``). How that stays exact and fast:

* At batch <= 8 the step is event-driven like the chip: only the weight rows of neurons that sent a message are
  gathered and summed in int32 (Lava's own arithmetic); a step in which nothing was sent needs no work at all.
* At larger batch the matmuls run in float64 BLAS. That is exact: |weight| <= 2**8, |message| < 2**31 (int32)
  and fan-in <= 2**13 keep every partial sum an integer below 2**52 < 2**53, where float64 represents all
  integers. The float result is converted to int64 (exact) and then to int32, which wraps modulo 2**32 exactly
  as Lava's int32 ``dot`` does (modular addition does not depend on the order of the sum). Wider layers fall
  back to int64 matmuls.
* At small batch all layers are one block matrix (zeros elsewhere): one call beats several small ones. A
  first Dense fed from outside (the host's messages) reads the input rows of the same block matrix.
* At large batch each layer multiplies only the source rows that sent anything, and only the robots that did
  where those are few: while an observation is held, each layer sends mostly at one of the K steps. Where the
  limit screen's bound on the sources (``LimitMonitor.source_bound``) proves it exact, a layer multiplies in
  float32, twice as fast (``_float32_weights``: weights over their common power of two, row sums x bound <
  2**24), else in float64.
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx.network import Layer

MAX_FLOAT_FAN_IN = 1 << 13
"""Largest fan-in whose float64 matmul is provably exact (see the module docstring)."""
FLOAT32_EXACT = 1 << 24
"""float32 holds every integer of magnitude up to 2**24."""
SPARSE_MAX_BATCH = 8
"""Up to this batch the Dense step multiplies only the rows that sent a message (the union over robots)."""
FUSED_MAX_BATCH = 64
"""Up to this batch the layers' weights are multiplied as one block matrix."""
ALL = "all"
"""``Synapses.written`` of a layer whose buffer rows may be nonzero for any robot."""


class Synapses:
    """The Dense layers of a network, reading the stacked messages of its sources.

    Args:
        dense: the network's Dense layers in order (SigmaDelta layers, then the Sigma output).
        n_delta: rows of the input Delta population (0 when layer 0 is a Dense fed from outside).
        batch: robots.

    Rows: the sources' messages are stacked as [Delta | SigmaDelta layers], or [external input | SigmaDelta
    layers] when the first Dense is fed from outside (``n_src`` rows); the buffer ``buf`` as [SigmaDelta layers
    | Sigma] (``n_den`` rows).
    """

    def __init__(self, dense: list[Layer], n_delta: int, batch: int) -> None:
        self.dense, self.batch = dense, int(batch)
        self.has_delta = n_delta > 0
        n_sd = sum(d.n_out for d in dense[:-1])
        n_ext = 0 if self.has_delta else dense[0].n_in
        n_src, n_den, b = n_ext + n_delta + n_sd, sum(d.n_out for d in dense), self.batch
        rshift = np.concatenate([np.full(d.n_out, max(-d.weight_exp, 0), np.int32) for d in dense])
        lshift = np.concatenate([np.full(d.n_out, max(d.weight_exp, 0), np.int32) for d in dense])
        self._rshift = (
            np.ascontiguousarray(np.broadcast_to(rshift[:, None], (n_den, b))) if rshift.any() else None
        )
        self._lshift = (
            np.ascontiguousarray(np.broadcast_to(lshift[:, None], (n_den, b))) if lshift.any() else None
        )

        # Row ranges: each Dense's output rows and the source rows it reads.
        self._den_rows, self._src_rows, self._weights = [], [], []
        spk_start, den_start = n_ext + n_delta, 0
        for k, d in enumerate(dense):
            self._den_rows.append(slice(den_start, den_start + d.n_out))
            if k == 0:
                self._src_rows.append(slice(0, spk_start))
            else:
                prev = dense[k - 1]
                self._src_rows.append(slice(spk_start, spk_start + prev.n_out))
                spk_start += prev.n_out
            den_start += d.n_out
            exact = d.n_in <= MAX_FLOAT_FAN_IN
            self._weights.append(d.weight.astype(np.float64 if exact else np.int64))
        self._float_ok = all(w.dtype == np.float64 for w in self._weights)
        self._f32 = [_float32_weights(d) for d in dense]
        graded = all(d.graded_input for d in dense)

        self._fused = None
        if graded and self._float_ok and n_src <= MAX_FLOAT_FAN_IN and b <= FUSED_MAX_BATCH:
            if n_den * n_src <= 4 * sum(d.n_in * d.n_out for d in dense):
                fused = np.zeros((n_den, n_src))
                for k in range(len(dense)):
                    fused[self._den_rows[k], self._src_rows[k]] = self._weights[k]
                self._fused = fused
        # Few robots send few messages (a few per step): gathering the weight rows of the neurons that sent
        # beats any dense matmul, and a silent step needs none at all. Exact for the same reason as above.
        self.sparse = self._fused is not None and b <= SPARSE_MAX_BATCH
        # In int32, as Lava computes it: numpy's int32 dot wraps the same way whichever rows take part, since
        # modular sums do not depend on the order or width of the partial sums.
        self._fused_t = np.ascontiguousarray(self._fused.T).astype(np.int32) if self.sparse else None

        i32 = np.int32
        self.buf = np.zeros((n_den, b), i32)
        """(n_den, B) what each Dense sends next step."""
        self._acc_t = np.zeros((b, n_den), i32)
        self._acc_f = np.zeros((n_den, b), np.float64)
        self._acc_i = np.zeros((n_den, b), np.int64)
        self._s_f = np.zeros((n_src, b), np.float64)
        self._buf_flat = self.buf.reshape(-1)
        self._tmp_den = np.zeros(n_den, i32)
        n_max = max(d.n_in for d in dense)
        layered = self._fused is None and self._float_ok
        self._s_32 = np.zeros((n_max, b), np.float32) if layered else None
        self._acc_32 = np.zeros((n_den, b), np.float32) if layered else None
        self.written: list = [None] * len(dense)
        """Per Dense, where its ``buf`` rows may be nonzero: None (nowhere), an array of robots, or ``ALL``; kept
        on the layered path only (``tracks_written``)."""
        self.tracks_written = self._fused is None and self._float_ok and not self.sparse
        """Whether ``written`` is kept (the layered path at large batch)."""

    def step(
        self, src: np.ndarray, sent: np.ndarray | None, bound: int | None = None, sources: list | None = None
    ) -> bool:
        """Fill ``buf`` from this step's stacked source messages ``src`` (n_src, B).

        ``sent`` is ``src != 0`` (needed on the event-driven path); ``bound``, where known, is at least every
        |src| (it lets the large-batch path multiply in float32 where that is exact); ``sources``, where known,
        says per Dense where its source rows may be nonzero (``ALL``, robots, or None: nowhere), so the layered
        path looks at those robots alone. Returns True when nothing was sent (the buffer is zero): then the
        next step is a no-op if its input is unchanged.
        """
        if self.sparse:
            return self._sparse_step(src, sent)
        if self._fused is None and self._float_ok:
            self._layered_step(src, sent, bound, sources)
        else:
            self._dense_step(src)
        return False

    def reset(self, cols=None) -> None:
        """Zero the buffers of robots ``cols`` (all when None)."""
        if cols is None:
            self.buf.fill(0)
            self.written = [None] * len(self.dense)
        else:
            self.buf[:, cols] = 0

    def _sparse_step(self, s_out: np.ndarray, sent: np.ndarray) -> bool:
        rows = (sent.reshape(-1) if self.batch == 1 else sent.any(axis=1)).nonzero()[0]
        if rows.size == 0:
            self.buf.fill(0)
            return True
        w = self._fused_t
        if self.batch == 1:
            s_flat, buf = s_out.reshape(-1), self._buf_flat
            if rows.size <= 2:  # one or two weight rows: adding them beats a matmul call
                np.multiply(w[rows[0]], s_flat[rows[0]], out=buf)
                if rows.size == 2:
                    np.multiply(w[rows[1]], s_flat[rows[1]], out=self._tmp_den)
                    buf += self._tmp_den
            else:
                np.dot(s_flat[rows], w[rows], out=buf)
        else:
            np.dot(s_out[rows].T, w[rows], out=self._acc_t)
            np.copyto(self.buf, self._acc_t.T)
        self._shift()
        return False

    def _layered_step(self, src_int: np.ndarray, sent: np.ndarray, bound: int | None, sources) -> None:
        # Layer by layer, only over the source rows that sent anything (in a held control step most layers
        # are nearly silent at most steps), and only over the robots that did where those are few. Every term
        # left out is zero, so the integer sums are those of the full product. Each layer's rows are shifted by
        # its weight exponent as they are written (a silent layer's zeros need none).
        buf = self.buf
        for k, d in enumerate(self.dense):
            src_rows, rows = self._src_rows[k], self._den_rows[k]
            hint = ALL if sources is None else sources[k]
            if hint is None:  # its sources sent nothing
                self._clear(k, rows)
                continue
            src = src_int[src_rows]
            if hint is ALL:
                block_sent = sent[src_rows]
            else:  # only these robots' sources can be nonzero: look at them alone
                src = src.take(hint, axis=1)
                block_sent = src != 0
            active = np.flatnonzero(block_sent.any(axis=1))
            if active.size == 0:
                self._clear(k, rows)
                continue
            local = np.flatnonzero(block_sent.any(axis=0))
            robots = local if hint is ALL else hint[local]
            few = robots.size * 4 <= self.batch or hint is not ALL
            if (
                few
            ):  # every source row of these few robots: a gather of the active rows costs more than it saves
                src = src.take(local, axis=1)
            elif active.size < d.n_in:
                src = src[active]
            f32 = self._f32[k]
            if f32 is not None and bound is not None and f32[1] * bound < FLOAT32_EXACT:
                w, shift, dtype = f32[0], f32[2], np.float32  # exact: see _float32_weights
            else:
                w, shift, dtype = self._weights[k], d.weight_exp, np.float64
            if active.size < d.n_in and not few:
                w = w[:, active]
            if not d.graded_input:
                src = src != 0
            if few:
                out = (w @ src.astype(dtype)).astype(np.int64 if dtype == np.float64 else np.int32)
                out = _shifted(out.astype(np.int32, copy=False), shift)  # int64 -> int32 wraps like Lava
                self._clear(k, rows)
                buf[rows.start : rows.stop, robots] = out
                self.written[k] = robots
                continue
            block = buf[rows]
            if dtype == np.float32:
                s32 = self._s_32[: src.shape[0]]
                np.copyto(s32, src, casting="unsafe")
                acc = self._acc_32[rows]
                np.matmul(w, s32, out=acc)
                np.copyto(block, acc, casting="unsafe")  # |sum| < 2**24: exact
            else:
                s_f = self._s_f[: src.shape[0]]
                np.copyto(s_f, src, casting="unsafe")
                acc = self._acc_f[rows]
                np.matmul(w, s_f, out=acc)
                np.copyto(self._acc_i[rows], acc, casting="unsafe")
                np.copyto(block, self._acc_i[rows], casting="unsafe")  # int64 -> int32 wraps like Lava
            _shifted(block, shift)
            self.written[k] = ALL

    def _clear(self, k: int, rows: slice) -> None:
        """Zero layer ``k``'s buffer rows where a past step wrote them."""
        written = self.written[k]
        if written is None:
            return
        if written is ALL:
            self.buf[rows] = 0
        else:
            self.buf[rows.start : rows.stop, written] = 0
        self.written[k] = None

    def _dense_step(self, src_int: np.ndarray) -> None:
        np.copyto(self._s_f, src_int)
        if self._fused is not None:
            np.dot(self._fused, self._s_f, out=self._acc_f)
        else:
            for k, d in enumerate(self.dense):
                src = self._s_f[self._src_rows[k]]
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
        np.copyto(self.buf, self._acc_i, casting="unsafe")  # int64 -> int32 wraps like Lava's int32 dot
        self._shift()

    def _shift(self) -> None:
        if self._lshift is not None:
            np.left_shift(self.buf, self._lshift, out=self.buf)
        if self._rshift is not None:
            np.right_shift(self.buf, self._rshift, out=self.buf)


def _shifted(block: np.ndarray, shift: int) -> np.ndarray:
    """``block`` (int32) shifted in place: left by ``shift`` where positive, right (floor) where negative."""
    if shift > 0:
        np.left_shift(block, shift, out=block)
    elif shift < 0:
        np.right_shift(block, -shift, out=block)
    return block


def _float32_weights(d: Layer) -> tuple[np.ndarray, int, int] | None:
    """A Dense layer's weights for an exact float32 matmul: ``(w', row_bound, shift)`` with w = 2**p w' (p <= 7,
    the weights' common power of two), row_bound the largest row sum of |w'|, and shift = p + weight_exp.

    With every |message| <= M and row_bound * M < 2**24, each partial sum of w' @ m is an integer below 2**24,
    which float32 holds exactly, so the float32 result S' is exact; the int32 sum Lava computes is S = 2**p S'
    (|S| < 2**31: no wrap), and its shift by weight_exp <= 0 is S' shifted by p + weight_exp (floor division
    by powers of two composes). None for a layer of binary input or a positive weight exponent.
    """
    if not d.graded_input or d.weight_exp > 0:
        return None
    w = d.weight.astype(np.int64)
    nonzero = w[w != 0]
    p = min(int(np.bitwise_and(nonzero, -nonzero).min()).bit_length() - 1, 7) if nonzero.size else 0
    reduced = w >> p  # exact: every weight is a multiple of 2**p
    row_bound = int(np.abs(reduced).sum(axis=1).max()) if reduced.size else 0
    return np.ascontiguousarray(reduced, np.float32), row_bound, p + d.weight_exp
