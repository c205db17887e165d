"""Per-layer rescaling of a ReLU MLP so its fixed-point SDNN uses the integer ranges well.

ReLU is positively homogeneous, so multiplying a hidden layer's weights and bias by S_l (and dividing the next
layer's weights by S_l) leaves the function unchanged. The network also sees ``input_gain * obs`` (W1 divided
by the gain), which spends more of the input neuron's 1/64 resolution on the observation. The output layer is
scaled per action and carries no bias; both are undone on the host::

    u   = c * x                         (HostCodec.encode)
    h1' = relu((S1 / c) W1 u + S1 b1)   = S1 h1
    h2' = relu((S2 / S1) W2 h1' + S2 b2) = S2 h2
    y_j = (S3_j / S2) W3_j h2'          = S3_j (W3 h2)_j
    a_j = y_j / S3_j + b3_j             (HostCodec.decode)

Each scale is made as large as the limits allow, layer by layer, because larger activations make the fixed
thresholds, the 1/32 bias steps and the 1/4096 message steps relatively finer, and larger weights use more of
the 8-bit range. The limits are: weights and hidden biases within +-3.97 (8 bit), and on the calibration
observations states (|sigma|, activations) within ``state_target`` of the 24-bit limit 32 and per-step
activation changes within ``message_target`` of the 16-bit limit 8.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import sdnn_from_arrays
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL


@dataclass
class ScaleLimits:
    """Bounds the rescaling keeps to on the calibration observations."""

    weight: float = fp.WEIGHT_LIMIT - 1 / fp.WEIGHT_SCALE
    """Largest |weight| / |hidden bias| in float; one LSB below the clamp so rounding cannot clip."""
    state_target: float = 24.0
    """Largest |state| allowed on calibration data (24-bit limit is 32; margin for unseen observations)."""
    message_target: float = 7.5
    """Largest per-step activation change allowed on calibration data (16-bit message limit is 8)."""
    max_input_gain: float = 4.0
    """Cap on the automatic input gain; the prototype found 3.5-4 best."""
    startup_messages: bool = True
    """Count the first observation, sent from the zero state as one message, against ``message_target``.

    Without it, messages at start-up (and across episode boundaries in the recording) can exceed 16 bits on
    Loihi 2; the Python simulation does not enforce the width, so turning it off buys resolution there only.
    """


@dataclass
class Scales:
    """The factors the rescaling chose."""

    input_gain: float
    """c: the network sees c * obs."""
    hidden: tuple[float, ...]
    """S_l of each hidden layer's activation (or, from ``netx.neuron_scales``, an array per layer)."""
    output: np.ndarray
    """S3_j per action."""


def float_layers(weights: list[np.ndarray], biases: list[np.ndarray], x: np.ndarray) -> list[np.ndarray]:
    """Pre-activations of each layer (the last without bias) of the float MLP on x (n, n_in), float64."""
    out, h = [], np.asarray(x, dtype=np.float64)
    for i, (w, b) in enumerate(zip(weights, biases, strict=False)):
        z = h @ w.T
        if i < len(weights) - 1:
            out.append(z + b)
            h = np.maximum(z + b, 0.0)
        else:
            out.append(z)
    return out


SEARCH_GAINS = (1.0, 0.7, 0.5, 0.35, 0.25)
"""Fractions of the largest allowed input gain tried by the search."""
SEARCH_FRACTIONS = tuple(np.geomspace(0.15, 1.0, 8))
"""Fractions of the largest allowed hidden scale tried by the search, per layer."""
SEARCH_SAMPLES = 1000
"""Calibration observations the search's error estimate uses (evenly spaced)."""
EMULATED_CANDIDATES = 12
"""Best candidates by the quantized estimate that are then run through the SDNN emulator at the thresholds."""
EMULATED_WINDOWS = (4, 250)
"""(robots, observations each): contiguous calibration windows the emulated comparison flies open loop."""


@dataclass
class SdnnTarget:
    """The fixed-point settings the scales will be used with, so the search can emulate them."""

    vth_mant: int
    """Hidden-layer vThMant."""
    input_vth_mant: int
    """Input layer vThMant."""
    steps_per_control: int = 4
    """Lava steps per observation."""
    sigma_delta: str = DEFAULT_MODEL
    """Which SigmaDelta model to emulate (``netx.sigma_delta``)."""


def choose_scales(
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    obs: np.ndarray,
    limits: ScaleLimits | None = None,
    input_gain: float | None = None,
    search: bool = True,
    target: SdnnTarget | None = None,
) -> Scales:
    """Scales within ``limits`` on the calibration observations ``obs`` (n, n_in).

    Without ``search`` every scale is the largest allowed, layer by layer. That is not always best: with the
    output scale pinned by its state bound, a larger S2 shrinks the last layer's weights (W3' = S3 / S2 W3)
    onto fewer 8-bit levels, and a larger input gain does the same to W1. So by default the input gain and the
    hidden scales are also tried at fractions of their largest values, and the choice with the smallest mean
    |action error| of the quantized network (8-bit weights and biases, inputs on the 1/64 grid; what the SDNN
    computes at threshold 0) against the float actor on the calibration data wins. Every candidate respects
    the limits, since scaling down only moves states and messages further from them.

    Thresholds change the picture (a smaller input gain makes a fixed input threshold coarser in observation
    units), so with a ``target`` the best candidates by that estimate are flown open loop through the SDNN
    emulator at the target's thresholds, on windows of the calibration data, and the best of those wins.
    """
    limits = limits or ScaleLimits()
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[0] < 2 or obs.shape[1] != weights[0].shape[1]:
        raise NetxError(f"calibration observations must be (n >= 2, {weights[0].shape[1]}); got {obs.shape}")
    pre = float_layers(weights, biases, obs)
    prepend = 0.0 if limits.startup_messages else None

    def step_change(a: np.ndarray) -> float:
        d = np.diff(a, axis=0, prepend=prepend) if prepend is not None else np.diff(a, axis=0)
        return float(np.abs(d).max())

    def bound(value: float, limit: float) -> float:
        return limit / value if value > 0 else np.inf

    fixed_gain = input_gain is not None
    if not fixed_gain:
        input_gain = min(
            limits.max_input_gain,
            bound(np.abs(obs).max(), limits.state_target),
            bound(step_change(obs), limits.message_target),
        )
    if not np.isfinite(input_gain) or input_gain <= 0:
        raise NetxError(f"input gain {input_gain} is not a positive number")

    # Bounds of each hidden scale that do not depend on the previous layer's scale.
    hidden_bounds = []
    for b, z in zip(biases[:-1], pre[:-1], strict=True):
        h = np.maximum(z, 0.0)
        hidden_bounds.append(
            min(
                bound(np.abs(b).max(), limits.weight),
                bound(max(np.abs(z - b).max(), h.max()), limits.state_target),  # sigma and act are states
                bound(step_change(h), limits.message_target),
            )
        )
    w_max = [np.abs(w).max() for w in weights[:-1]]
    out_w_max = np.abs(weights[-1]).max(axis=1)
    out_bounds = np.array(
        [bound(np.abs(pre[-1][:, j]).max(), limits.state_target) for j in range(len(out_w_max))]
    )

    def build(gain: float, fractions) -> Scales:
        hidden, prev = [], gain
        for f, u, m in zip(fractions, hidden_bounds, w_max, strict=True):
            prev = f * min(u, prev * bound(m, limits.weight))
            hidden.append(float(prev))
        output = np.minimum(out_bounds, prev * np.array([bound(m, limits.weight) for m in out_w_max]))
        output[~np.isfinite(output)] = 1.0  # an action whose row is all zero: any scale works
        return Scales(input_gain=float(gain), hidden=tuple(hidden), output=output)

    greedy = build(input_gain, [1.0] * len(hidden_bounds))
    if not search:
        return greedy
    idx = np.linspace(0, len(obs) - 1, min(len(obs), SEARCH_SAMPLES)).astype(int)
    sample = obs[idx]
    truth = np.clip(float_layers(weights, biases, sample)[-1] + biases[-1], -1.0, 1.0)
    gains = [input_gain] if fixed_gain else [input_gain * g for g in SEARCH_GAINS]
    candidates = [greedy] + [
        build(gain, fractions)
        for gain in gains
        for fractions in itertools.product(SEARCH_FRACTIONS, repeat=len(hidden_bounds))
    ]
    errors = [quantized_error(weights, biases, c, sample, truth) for c in candidates]
    order = np.argsort(errors, kind="stable")
    if target is None:
        return candidates[order[0]]
    shortlist = [candidates[0]] + [candidates[i] for i in order[:EMULATED_CANDIDATES] if i != 0]
    emulated = [emulated_error(weights, biases, c, obs, target) for c in shortlist]
    return shortlist[int(np.argmin(emulated))]


def quantized_error(
    weights: list[np.ndarray], biases: list[np.ndarray], scales: Scales, obs: np.ndarray, target: np.ndarray
) -> float:
    """Mean |action error| with ``scales`` after slayer's 8-bit quantization, inputs on the 1/64 grid."""
    sw, sb = apply_scales(weights, biases, scales)
    qw = [fp.quantize_8bit(w) for w in sw]
    qb = [fp.quantize_8bit(b) for b in sb] + [np.zeros(sw[-1].shape[0])]
    u = np.rint(obs * scales.input_gain * fp.WEIGHT_SCALE) / fp.WEIGHT_SCALE
    y = float_layers(qw, qb, u)[-1] / scales.output + biases[-1]
    return float(np.abs(np.clip(y, -1.0, 1.0) - target).mean())


def emulated_error(
    weights: list[np.ndarray], biases: list[np.ndarray], scales: Scales, obs: np.ndarray, target: SdnnTarget
) -> float:
    """Mean |action error| of the SDNN with ``scales`` flown open loop (emulated) on calibration windows."""
    sw, sb = apply_scales(weights, biases, scales)
    to_int = [fp.quantize_8bit(a, descale=True).astype(int) for a in (*sw, *sb)]
    net = sdnn_from_arrays(to_int[: len(sw)], to_int[len(sw) :], target.vth_mant, target.input_vth_mant)
    meta = SdnnMetadata(
        obs_dim=obs.shape[1],
        action_dim=sw[-1].shape[0],
        layer_scales=scales.hidden,
        threshold=target.vth_mant / fp.WEIGHT_SCALE,
        input_threshold=target.input_vth_mant / fp.WEIGHT_SCALE,
        codec=HostCodec(
            scales.input_gain, scales.output, biases[-1], steps_per_control=target.steps_per_control
        ),
    )
    robots, length = EMULATED_WINDOWS
    length = min(length, len(obs) // robots) or len(obs)
    robots = min(robots, len(obs) // length)
    starts = np.linspace(0, len(obs) - length, robots).astype(int)
    windows = np.stack([obs[s : s + length] for s in starts], axis=1)  # (length, robots, n_in)
    truth = np.clip(float_layers(weights, biases, windows.reshape(-1, obs.shape[1]))[-1] + biases[-1], -1, 1)
    emu = Emulator(net, batch=robots, sigma_delta=target.sigma_delta, meta=meta, counting=False)
    actions = np.stack([emu.act(o) for o in windows])
    return float(np.abs(actions.reshape(truth.shape) - truth).mean())


def apply_scales(
    weights: list[np.ndarray], biases: list[np.ndarray], scales: Scales
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Scaled weights and hidden biases (the output bias is left to the host, see ``Scales``)."""
    prev = scales.input_gain
    new_w, new_b = [], []
    # A scale is one number per layer or one per neuron (``netx.neuron_scales``); rows scale by s, columns by
    # the previous layer's 1 / s.
    for w, b, s in zip(weights[:-1], biases[:-1], scales.hidden, strict=False):
        new_w.append(w * (np.reshape(s, (-1, 1)) / np.reshape(prev, (1, -1))))
        new_b.append(b * s)
        prev = s
    new_w.append(weights[-1] * (scales.output[:, None] / np.reshape(prev, (1, -1))))
    return new_w, new_b


def scaled_float_actions(
    weights: list[np.ndarray], biases: list[np.ndarray], scales: Scales, obs: np.ndarray
) -> np.ndarray:
    """The rescaled float network's actions (unclipped); the original's up to float rounding."""
    sw, sb = apply_scales(weights, biases, scales)
    y = float_layers(
        sw, sb + [np.zeros(sw[-1].shape[0])], np.asarray(obs, dtype=np.float64) * scales.input_gain
    )[-1]
    return y / scales.output + biases[-1]
