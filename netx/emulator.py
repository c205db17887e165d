"""Batched, bit-exact numpy emulator of a netx SDNN as Lava 0.10.0 runs it with ``select_tag='fixed_pt'``.

It reproduces ``PyDeltaModelFixed`` (Input block), ``PyDenseModelBitAcc`` (its one-step delay included;
``neuroflyer.netx.emulator_synapses``), ``PySigmaModelFixed``, and the SigmaDelta model chosen by name
(``neuroflyer.netx.sigma_delta``: ``chip``, lava 0.10.0's stock ``PySigmaDeltaModelFixed``, or ``corrected``,
``neuroflyer.netx.lava_models.PySigmaDeltaModelFixedCorrected``), for B robots at once. ``neuroflyer verify``
checks it against Lava. Beside the outputs it counts activity and every value beyond Loihi 2's 16-bit messages
and 24-bit states (``neuroflyer.netx.emulator_counts``); it never changes such a value, because Lava's CPU
models do not either.

How it stays exact and fast:

* State arrays are int32 like Lava's Vars and ports, so additions, shifts and comparisons wrap exactly as
  Lava's numpy int32 arithmetic does (int64 would differ in shifts and comparisons after an overflow; sums
  are modular either way).
* Each Dense sends the buffer it computed on the previous step, so at step t every neuron's input is already
  known when the step starts. All neuron populations are therefore updated together in one set of numpy
  calls on stacked (neurons, batch) arrays.
* A step after a silent one with an unchanged input is skipped outright (every state would come out
  unchanged). A test checks this and the synapses' event-driven path against the dense ones and against Lava.
* At large batch the neurons are updated layer by layer instead, only on the robots whose input or reset can
  change them (``neuroflyer.netx.emulator_neurons``, with its proof); a test checks it against the stacked update.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator_counts import (
    COUNT_CHUNK,
    Counts,
    LimitMonitor,
    LimitViolations,
    layer_names,
    limit_violations,
)
from neuroflyer.netx.emulator_neurons import LayerwiseNeurons, limit_blocks
from neuroflyer.netx.emulator_synapses import Synapses
from neuroflyer.netx.episode_clock import EpisodeClock
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host_plan import HostPlan
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import DELTA, SIGMA, SIGMA_DELTA, NetxNetwork
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, check_model, is_corrected


class Emulator:
    """B copies of a netx SDNN stepped in lockstep.

    Args:
        net: the network (``load_network``).
        batch: number of independent robots.
        sigma_delta: SigmaDelta model, ``chip`` (default) or ``corrected`` (``neuroflyer.netx.sigma_delta``).
        meta: the project's metadata; needed only by ``act``.
        track_peaks: record the largest |state| and |message| per layer (for the conversion report).
        counting: accumulate message and synaptic-operation counts (two numpy calls per step).
        check_limits: count values beyond 16-bit messages and 24-bit states (three numpy calls per step).
    """

    def __init__(
        self,
        net: NetxNetwork,
        batch: int = 1,
        sigma_delta: str = DEFAULT_MODEL,
        meta: SdnnMetadata | None = None,
        track_peaks: bool = False,
        counting: bool = True,
        check_limits: bool = True,
    ) -> None:
        layers = net.layers
        if any(layer.neuron == SIGMA for layer in layers[:-1]) or layers[-1].neuron != SIGMA:
            raise NetxError(f"{net.path}: the emulator needs exactly one Sigma layer, the last")
        if any(layer.neuron == DELTA for layer in layers[1:]):
            raise NetxError(f"{net.path}: an Input (Delta) block is only supported as the first layer")
        self.net, self.batch, self.meta = net, int(batch), meta
        self.sigma_delta = check_model(sigma_delta)
        self.corrected = is_corrected(sigma_delta)
        self.track_peaks, self.counting, self.check_limits = track_peaks, counting, check_limits
        self.has_delta = layers[0].neuron == DELTA
        self.dense = [layer for layer in layers if layer.neuron != DELTA]
        self.spiking = [layer for layer in layers if layer.neuron != SIGMA]
        self.n_delta = layers[0].n_out if self.has_delta else 0
        self.n_sd = sum(layer.n_out for layer in layers if layer.neuron == SIGMA_DELTA)
        self.n_in, self.n_out = net.n_in, net.n_out
        n_in, n_spk, n_den, b = self.n_in, self.n_delta + self.n_sd, self.n_sd + self.n_out, self.batch
        self._syn = Synapses(self.dense, self.n_delta, b)
        self._sparse = self._syn.sparse

        i32 = np.int32
        vth = np.concatenate([np.full(layer.n_out, layer.vth, i32) for layer in self.spiking])
        biases = [layer.bias for layer in layers if layer.neuron == SIGMA_DELTA]
        bias = (np.concatenate(biases) if biases else np.zeros(0, i32)).astype(i32)
        # Everything the limit check reads is one stacked array: [input | messages | act | sigma].
        self._mon = np.zeros((n_in + 2 * n_spk + n_den, b), i32)
        self._x = self._mon[:n_in]
        self._msg_rows = slice(n_in, n_in + n_spk)
        self._s_out = self._mon[self._msg_rows]
        # What the Dense layers read: the spiking populations' messages, and the input where it feeds a Dense.
        self._src = self._mon[n_in if self.has_delta else 0 : n_in + n_spk]
        self._n_ext = 0 if self.has_delta else n_in
        self._act = self._mon[n_in + n_spk : n_in + 2 * n_spk]
        self._sigma = self._mon[n_in + 2 * n_spk :]
        in_bits = fp.STATE_BITS - fp.STATE_SHIFT if self.has_delta else fp.MESSAGE_BITS
        self._limits = LimitMonitor(limit_blocks(self.dense, n_in, self.n_delta, in_bits), b, self._msg_rows)
        # r = residue - act folds Lava's two states into one: delta = act_new + r, and then r -= what was sent
        # (residue' - act_new = delta - sent - act_new = r - sent).
        self._r = np.zeros((n_spk, b), i32)
        self._delta = np.zeros((n_spk, b), i32)
        self._tmp = np.zeros((n_spk, b), i32)
        self._mask = np.zeros((n_spk, b), i32)  # int32, not bool: int32 * int32 is much faster than * bool
        self._s = np.zeros((n_spk, b), i32)
        self._y = self._sigma[self.n_sd :]
        # Constants as full arrays of the operands' shape: broadcasting a scalar or a column costs numpy
        # ~0.4 us per call, more than the arithmetic at small batch.
        self._zeros = np.zeros((n_spk, b), i32)
        self._src_zeros = np.zeros(self._src.shape, i32)
        # The SigmaDelta rows as fixed views: slicing anew every step costs more than the arithmetic at batch 1.
        self._sigma_sd, self._act_sd, self._zeros_sd = (
            self._sigma[: self.n_sd],
            self._act[self.n_delta :],
            self._zeros[self.n_delta :],
        )
        self._state_exp = np.full((n_spk, b), fp.STATE_EXP, i32)
        self._in_shift = np.full((self.n_delta, b), fp.STATE_SHIFT, i32)
        self._vth = np.ascontiguousarray(np.broadcast_to(vth[:, None], (n_spk, b)))
        self._bias = np.ascontiguousarray(np.broadcast_to(bias[:, None], (self.n_sd, b)))
        self._any_vth = bool(vth.any())
        # Counting: each step writes the sources' nonzero mask into the next slot; full chunks are summed at once.
        self._nonzero = np.zeros((COUNT_CHUNK, *self._src.shape), bool)
        self._row_counts = np.zeros(self._src.shape, np.int64)
        self._plan: HostPlan | None = None
        # At large batch the neurons are updated layer by layer, only where they can change (exact: see there).
        self._layerwise = LayerwiseNeurons(self) if self._syn.tracks_written else None
        self.reset()

    @classmethod
    def from_file(
        cls, path: str | Path, batch: int = 1, sigma_delta: str = DEFAULT_MODEL, **kwargs
    ) -> Emulator:
        """Load a netx file into an emulator; kwargs as the class.

        A file with the project's metadata is checked first (``neuroflyer.netx.validate``), since ``act`` feeds
        it; a plain netx file (such as lava-dl's PilotNet) is run as it is.
        """
        from neuroflyer.netx.validate import load_any

        net, meta = load_any(path)
        return cls(net, batch, sigma_delta, meta, **kwargs)

    def reset(self, rows: np.ndarray | list[int] | None = None) -> None:
        """Zero the network state, as a freshly built Lava network starts.

        Args:
            rows: batch indices (or a boolean mask of length B) of the robots to reset, e.g. those whose
                episode just ended, with their limit counts; None resets all of them and every count.
        """
        self._quiet, self._last_x = False, None
        if rows is not None:
            cols = np.asarray(rows)
            for arr in (self._mon, self._r):
                arr[:, cols] = 0
            self._syn.reset(cols)
            self._limits.reset(cols)
            self._clock.reset(cols)
            if self._layerwise is not None:
                self._layerwise.reset(cols)
            return
        for arr in (self._mon, self._r, self._row_counts, self._nonzero):
            arr.fill(0)
        self._syn.reset()
        self._limits.reset()
        if self._layerwise is not None:
            self._layerwise.reset()
        self._slot = 0
        self._steps = 0
        self._clock = EpisodeClock(self.batch)  # Lava steps since each robot's reset (ramp, dither)
        self._peak_state = np.zeros(len(self.net.layers), np.int64)
        self._peak_message = np.zeros(len(self.net.layers), np.int64)
        self.saturated = 0
        """Observation entries ``act`` saturated at the input limit since the last full reset."""

    def step(self, x_int: np.ndarray, output: bool = True) -> np.ndarray | None:
        """One Lava time step.

        Args:
            x_int: (B, n_in) integers: for a Delta input layer its ``a_in`` (x * 2**6), else the first Dense's
                input spikes. Cast to int32 like Lava's int32 source.
            output: return the output (False: None, for a step whose output nobody reads; ``output()``).

        Returns:
            (B, n_out) int32 output of the final Sigma at this step (a new array).
        """
        x = x_int if type(x_int) is np.ndarray else np.asarray(x_int)
        key = (x.dtype, x.shape, x.tobytes()) if self._sparse else None  # only the event-driven path is quiet
        if self._quiet and key == self._last_x:
            # Nothing was sent last step and the input is unchanged: every state would come out as it is, so
            # the step is a no-op (typical while an observation is held). Lava does the same work regardless.
            self._steps += 1
            if self.check_limits:
                self._limits.repeat_states()
            return self._y.T.copy() if output else None
        self._last_x = key
        nd, nsd = self.n_delta, self.n_sd
        act, delta, s, s_out, sigma = self._act, self._delta, self._s, self._s_out, self._sigma
        np.copyto(self._x, x.T, casting="unsafe")  # wraps like Lava's int32 source
        if self._layerwise is not None:
            self._layerwise.update()
        else:
            # Neuron dynamics of every population at once; inputs are last step's Dense buffers.
            sigma += self._syn.buf
            if self.has_delta:
                np.left_shift(self._x, self._in_shift, out=act[:nd])
            if nsd:
                np.add(self._sigma_sd, self._bias, out=self._act_sd)
                np.maximum(self._act_sd, self._zeros_sd, out=self._act_sd)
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
                self._r -= s  # the chip's model: the dropped bits are gone
        if self.check_limits:
            self._limits.check(self._mon, None if self._layerwise is None else self._layerwise.changed)
        if self.track_peaks:
            self._record_peaks()
        sent = self._nonzero[self._slot]
        np.not_equal(self._src, self._src_zeros, out=sent)
        if self.counting:
            self._slot += 1
            if self._slot == COUNT_CHUNK:
                self._flush_counts()
        bound = self._limits.source_bound if self.check_limits else None
        sources = None if self._layerwise is None else self._layerwise.sources()
        self._quiet = self._syn.step(self._src, sent, bound, sources)
        self._steps += 1
        return self._y.T.copy() if output else None

    def output(self) -> np.ndarray:
        """(B, n_out) int32 output of the final Sigma at the last step (a new array)."""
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
        y = self.control_output(obs)  # refuses a network without metadata
        return self.host_plan().decode(y)

    def control_output(self, obs: np.ndarray) -> np.ndarray:
        """One control step's Lava steps (``control_inputs``); the output integers of the last, (B, n_out)."""
        for x_step in self.control_inputs(obs):
            self.step(x_step, output=False)
        return self.output()

    def control_inputs(self, obs: np.ndarray):
        """The integer input of each Lava step of one control step, as the host feeds them: K arrays, and the
        pre-roll's P more before them at an episode's first control step, each encoded by the file's host
        codec (``netx.host.HostCodec.encode``) at its Lava step, which it advances. ``saturated`` counts the
        entries saturated at the control step's last step. ``act`` and anything replaying a flight step by
        step go through here, so they feed the network alike.
        """
        plan = self.host_plan()  # refuses a network without metadata
        codec, clock = self.meta.codec, self._clock
        first = clock.min() == 0
        if first and codec.clock.preroll_steps and clock.max():
            raise NetxError(f"{self.net.path}: a pre-rolled start-up ramp needs every robot reset together")
        # The plan encodes a (B, n) float array at one step for all robots; anything else goes to the codec.
        planned = type(obs) is np.ndarray and obs.shape == plan.obs_shape and obs.dtype == np.float64
        x_step, n_sat, ramp = None, 0, codec.ramp_steps
        for _ in range(codec.clock.steps_of_control(first)):
            clock.advance()
            # Within a control step the input changes only while the ramp rises.
            if x_step is None or (ramp and clock.min() <= ramp):
                t = clock.now()
                x_step, n_sat = plan.encode(obs, t) if planned and type(t) is int else codec.encode(obs, t)
            yield x_step
        self.saturated += n_sat

    def host_plan(self) -> HostPlan:
        """The host codec's encode and decode at this batch (``netx.host_plan``), made once per codec."""
        if self.meta is None:
            raise NetxError(f"{self.net.path}: no neuroflyer metadata, so observations cannot be quantized")
        if self._plan is None or self._plan.codec is not self.meta.codec:
            self._plan = HostPlan(self.meta.codec, self.batch, self.meta.obs_dim, self.n_out)
        return self._plan

    def counts(self) -> Counts:
        """Messages and synaptic operations per layer per inference since the last full ``reset``.

        The output Sigma sends its whole state every step, so its messages are ``n_out`` per inference.
        """
        messages, synops = self.activity_totals()
        n = max(self._steps * self.batch, 1)
        first = 1 if self.has_delta else 0
        dense_macs = np.zeros(len(messages))
        for k, d in enumerate(self.dense):
            dense_macs[first + k] = d.n_in * d.n_out
        names = layer_names(self.net)
        return Counts(names, messages / n, synops / n, dense_macs, self._steps * self.batch)

    def activity_totals(self) -> tuple[np.ndarray, np.ndarray]:
        """(messages, synops), int64 per layer (``layer_names``) summed over robots and steps since the last
        full ``reset``: the nonzero graded spikes each layer sent (the output Sigma: ``n_out`` a step), and the
        synaptic operations of each layer's Dense (its nonzero input messages x its fan-out)."""
        self._flush_counts()
        rows = self._row_counts.sum(axis=1)
        n_ext, rows = self._n_ext, rows[self._n_ext :]
        nnz, start = [], 0
        for layer in self.spiking:
            nnz.append(int(rows[start : start + layer.n_out].sum()))
            start += layer.n_out
        messages = np.array([*nnz, self._steps * self.batch * self.n_out], np.int64)
        src = nnz if self.has_delta else [int(self._row_counts[:n_ext].sum()), *nnz]
        synops = np.zeros(len(messages), np.int64)
        first = 1 if self.has_delta else 0
        for k, d in enumerate(self.dense):
            synops[first + k] = src[k] * d.n_out
        return messages, synops

    def layer_states(self, robot: int = 0) -> list[dict[str, np.ndarray]]:
        """Each layer's neuron state of robot ``robot`` as Lava's neuron processes hold it (int32 copies, in
        ``layer_names`` order): a Delta's ``act`` and ``residue``, a SigmaDelta's ``sigma``, ``act`` and
        ``residue``, the Sigma's ``sigma``."""
        out, spk, den = [], 0, 0
        for layer in self.net.layers:
            state = {}
            if layer.neuron != DELTA:
                state["sigma"] = self._sigma[den : den + layer.n_out, robot].copy()
                den += layer.n_out
            if layer.neuron != SIGMA:
                act = self._act[spk : spk + layer.n_out, robot]
                state["act"] = act.copy()
                state["residue"] = act + self._r[spk : spk + layer.n_out, robot]  # r = residue - act
                spk += layer.n_out
            out.append(state)
        return out

    def limit_violations(self) -> LimitViolations:
        """Messages beyond 16 bits and states beyond 24 bits per layer and robot since the last reset."""
        return limit_violations(self.net, self._limits.counts, self.n_in, self.n_delta + self.n_sd)

    def peaks(self) -> dict[str, np.ndarray]:
        """Largest |state| (act, and sigma for SigmaDelta/Sigma) and |message| per layer, as floats."""
        return {
            "state": self._peak_state / float(1 << fp.OUTPUT_EXP),
            "message": self._peak_message / float(1 << fp.MESSAGE_EXP),
        }

    def _flush_counts(self) -> None:
        # Summed as uint8 (exact: at most COUNT_CHUNK < 256 per entry), several times faster than bool's sum.
        self._row_counts += self._nonzero[: self._slot].view(np.uint8).sum(axis=0, dtype=np.uint8)
        self._slot = 0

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
