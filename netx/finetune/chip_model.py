"""The exported SDNN as a differentiable torch model whose forward pass is the chip's arithmetic, bit for bit.

Forward: one exact pass (no gradient) runs what Lava 0.10.0's ``fixed_pt`` models and Loihi 2 compute, in
float64 tensors that hold the integers exactly (every value is a multiple of 2**-18 below 2**13, well inside
float64's 53 bits): the host's quantized (ramped, saturated) observation, the Input Delta, each Dense with its
one-step delay, the SigmaDelta residue with the stock model's truncation (``s >> 6`` drops bits the residue
still counts as sent) or the corrected one, and the output Sigma.

Backward: the same values are rebuilt as a graph in which each sigma-delta pair passes gradients straight
through (what the next layer reconstructs = activation - reconstruction error, the error detached), weights
and biases are quantized with slayer's 8-bit straight-through ``quantize`` (steps of 2/64, clamped to
[-4, 3.97]), and thresholds are rounded to the chip's 1/64 steps with a straight-through estimator. The
threshold gradient is slayer's (``slayer/axon/delta.py``, ``_DeltaUnit.backward``): -delta * exp(-(|delta| -
theta) / tau) / theta where a change was sent, -sign(delta) where it was held back, summed into what the next
layer reconstructs.

A test checks the forward actions against ``neuroflyer.netx.emulator.Emulator`` on the exported file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.host import HostCodec

MSG = float(1 << fp.MESSAGE_EXP)
"""Graded spikes are multiples of 2**-12 in float units."""
IN_LSB = float(fp.WEIGHT_SCALE)
"""The input neuron's a_in is a multiple of 2**-6 in float units."""


@dataclass
class ChipParams:
    """A converted SDNN in float units (file integers / 64), plus what the host does around it."""

    weights: list[np.ndarray]
    """(out, in) weights of the Dense layers (one per hidden layer, then the output's), file integers / 64."""
    biases: list[np.ndarray]
    """Hidden biases, file integers / 64."""
    vth_mant: list[int]
    """vThMant of each hidden SigmaDelta layer."""
    input_vth_mant: int
    """vThMant of the input Delta layer."""
    codec: HostCodec
    """The host's settings (``netx.host``); its output bias is learnt."""
    extra: dict = field(default_factory=dict)
    """Anything else carried through unchanged (metadata fields)."""


def _ste(x: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    return x + (q - x).detach()


def quantize_8bit(w: torch.Tensor) -> torch.Tensor:
    """slayer's ``Neuron.quantize_8bit`` (round to 2/64 straight through, then clamp to [-256/64, 254/64])."""
    from lava.lib.dl.slayer.utils import quantize

    step = fp.WEIGHT_STEP / fp.WEIGHT_SCALE
    return quantize(w, step=step).clamp(fp.WEIGHT_MIN / fp.WEIGHT_SCALE, fp.WEIGHT_MAX / fp.WEIGHT_SCALE)


def dithered(obs: np.ndarray, p: ChipParams) -> np.ndarray:
    """(B, C, n) observations per control step with the host's dither added (``netx.host``)."""
    return np.asarray(obs, dtype=np.float64) + p.codec.dither_offset(np.arange(obs.shape[1]))


def quantized_inputs(obs: np.ndarray, p: ChipParams) -> np.ndarray:
    """(B, C, n) observations per control step -> (B, P + C*K, n) input integers per Lava step (as floats),
    as the host feeds them: each control step's held K times, the first's P more before them, each encoded by
    the host codec at its Lava step (``netx.host.HostCodec.encode``)."""
    obs = p.codec.clock.hold(np.asarray(obs, dtype=np.float64), axis=1)
    q, _ = p.codec.encode(obs, np.arange(1, obs.shape[1] + 1))
    return q.astype(np.float64)


class ChipSdnn(nn.Module):
    """Learnable weights, hidden biases, per-layer thresholds and output bias of an SDNN of any depth."""

    def __init__(self, p: ChipParams, corrected: bool = False, learn_thresholds: bool = True, tau_grad=0.5):
        super().__init__()
        f64 = torch.float64
        self.p, self.corrected, self.tau_grad = p, bool(corrected), float(tau_grad)
        self.weights = nn.ParameterList([nn.Parameter(torch.tensor(w, dtype=f64)) for w in p.weights])
        self.biases = nn.ParameterList([nn.Parameter(torch.tensor(b, dtype=f64)) for b in p.biases])
        mants = [*p.vth_mant]
        self.thresholds = nn.Parameter(torch.tensor(mants, dtype=f64) / fp.WEIGHT_SCALE)
        self.thresholds.requires_grad_(learn_thresholds)
        self.output_bias = nn.Parameter(torch.tensor(p.codec.output_bias, dtype=f64))
        self.register_buffer("output_scale", torch.tensor(p.codec.output_scale, dtype=f64))

    # ------------------------------------------------------------------ the exported values
    def q_weights(self) -> list[torch.Tensor]:
        return [quantize_8bit(w) for w in self.weights]

    def q_biases(self) -> list[torch.Tensor]:
        return [quantize_8bit(b) for b in self.biases]

    def q_thresholds(self) -> torch.Tensor:
        """Thresholds on the chip's 1/64 grid (straight through), never negative."""
        th = self.thresholds.clamp(min=0.0)
        return _ste(th, torch.round(th * fp.WEIGHT_SCALE) / fp.WEIGHT_SCALE)

    def vth_mant(self) -> list[int]:
        return [int(round(float(t) * fp.WEIGHT_SCALE)) for t in self.q_thresholds().detach()]

    def exported(self) -> ChipParams:
        """The parameters as the file will hold them (quantized), for writing or flying."""
        with torch.no_grad():
            return ChipParams(
                weights=[w.numpy().copy() for w in self.q_weights()],
                biases=[b.numpy().copy() for b in self.q_biases()],
                vth_mant=self.vth_mant(),
                input_vth_mant=self.p.input_vth_mant,
                codec=self.p.codec.replace(output_bias=self.output_bias.detach().numpy().copy()),
                extra=dict(self.p.extra),
            )

    # ------------------------------------------------------------------ forward
    @staticmethod
    def exact_pass(x_in: np.ndarray, ws, bs, vth_in: float, vths, corrected: bool):
        """The chip's pass over (B, T, n_in) input integers, in numpy float64 (exact, see the module doc).

        Returns time-major arrays: the input layer's messages (T, B, n_in), per hidden layer its activations,
        deltas and messages (T, B, n), and the output sigma (T, B, n_out).
        """
        a_in = np.ascontiguousarray(np.swapaxes(np.asarray(x_in, np.float64), 0, 1)) / IN_LSB
        t_len, b, _ = a_in.shape
        n_h = [w.shape[0] for w in ws[:-1]]
        m0 = np.zeros_like(a_in)
        act0, r0 = np.zeros_like(a_in[0]), np.zeros_like(a_in[0])
        sig = [np.broadcast_to(bs[k], (b, n)).copy() for k, n in enumerate(n_h)]
        act = [np.zeros((b, n)) for n in n_h]
        res = [np.zeros((b, n)) for n in n_h]
        bufs = [np.zeros((b, w.shape[0])) for w in ws]
        y = np.zeros((b, ws[-1].shape[0]))
        acts = [np.zeros((t_len, b, n)) for n in n_h]
        deltas = [np.zeros((t_len, b, n)) for n in n_h]
        msgs = [np.zeros((t_len, b, n)) for n in n_h]
        ys = np.zeros((t_len, b, ws[-1].shape[0]))
        wt = [np.ascontiguousarray(w.T) for w in ws]
        for t in range(t_len):
            for k in range(len(n_h)):
                sig[k] += bufs[k]
            y += bufs[-1]
            ys[t] = y
            d0 = a_in[t] - act0 + r0
            s0 = d0 * (np.abs(d0) >= vth_in)
            r0, act0 = d0 - s0, a_in[t]
            m0[t] = s0
            sent = [s0]
            for k in range(len(n_h)):
                a_new = np.maximum(sig[k], 0.0)
                d = a_new - act[k] + res[k]
                s = d * (np.abs(d) >= vths[k])
                m = np.floor(s * MSG) / MSG
                res[k] = d - (m if corrected else s)
                act[k] = a_new
                acts[k][t], deltas[k][t], msgs[k][t] = a_new, d, m
                sent.append(m)
            bufs = [sent[k] @ wt[k] for k in range(len(ws))]  # delivered next step (the Dense delay)
        return m0, acts, deltas, msgs, ys

    def forward(self, x_in: torch.Tensor) -> dict:
        """Run (B, T, n_in) input integers (``quantized_inputs``) through the chip arithmetic.

        Returns a dict: ``y`` (B, T, n_out) output sigma in float units (exact), ``actions`` (B, T // K,
        n_out) the host's actions at each control step's last Lava step (``finish``), ``acts``/``msgs``/``sigmas``
        per hidden layer (for penalties: a sigma below -32 breaks the 24-bit state as one above does), all
        carrying the straight-through gradients.
        """
        ws, bs, vths = self.q_weights(), self.q_biases(), self.q_thresholds()
        with torch.no_grad():
            exact = self.exact_pass(
                x_in.numpy(),
                [w.numpy() for w in ws],
                [b.numpy() for b in bs],
                self.p.input_vth_mant / fp.WEIGHT_SCALE,
                [float(v) for v in vths],
                self.corrected,
            )
        m0, acts_x, deltas_x, msgs_x, ys_x = (_batch_major(e) for e in exact)
        recon = torch.cumsum(m0, dim=1)  # what layer 1's Dense has received, exactly (no parameters)
        acts, msgs, sigmas = [], [], []
        for k in range(len(bs)):
            sigma = _delayed(recon) @ ws[k].T + bs[k]
            act = torch.clamp(sigma, min=0.0)
            sigmas.append(sigma)
            err = (act - torch.cumsum(msgs_x[k], dim=1)).detach()
            recon = act - err + self._threshold_term(deltas_x[k], vths[k])
            acts.append(act)
            msgs.append(torch.diff(recon, dim=1, prepend=torch.zeros_like(recon[:, :1])))
        y = _delayed(recon) @ ws[-1].T
        y = _ste(y, ys_x)  # equal up to float rounding; the exact value keeps the forward bit-exact
        y_ctrl = y[:, self.p.codec.clock.readout()]
        actions = self.finish(y_ctrl / self.output_scale + self.output_bias)
        return {"y": y, "actions": actions, "acts": acts, "msgs": msgs, "sigmas": sigmas}

    def finish(self, a: torch.Tensor) -> torch.Tensor:
        """The host's head and clip (``HostCodec.finish``) on pre-head actions, differentiably."""
        codec = self.p.codec
        if codec.head == "tanh":
            a = torch.tanh(a)
        if not codec.clip_actions:
            return a
        low, high = (torch.as_tensor(v, dtype=a.dtype) for v in (codec.action_low, codec.action_high))
        return torch.minimum(torch.maximum(a, low), high)

    def _threshold_term(self, delta: torch.Tensor, vth: torch.Tensor) -> torch.Tensor:
        """Zero in value; its gradient with respect to the threshold is slayer's, summed over time."""
        if not self.thresholds.requires_grad:
            return torch.zeros((), dtype=torch.float64)
        th = vth.detach().clamp(min=1.0 / MSG)
        sub = delta.abs() - th
        g = torch.where(sub > 0, -delta * torch.exp(-sub / self.tau_grad) / th, -torch.sign(delta))
        return (vth - vth.detach()) * torch.cumsum(g, dim=1).detach()


def _batch_major(x):
    if isinstance(x, list):
        return [_batch_major(v) for v in x]
    return torch.from_numpy(np.ascontiguousarray(np.swapaxes(x, 0, 1)))


def _delayed(x: torch.Tensor) -> torch.Tensor:
    """x shifted one Lava step later along dim 1 (a Dense delivers at t + 1 what it received at t)."""
    return torch.cat([torch.zeros_like(x[:, :1]), x[:, :-1]], dim=1)
