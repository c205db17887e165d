"""Per-layer rescaling of a ReLU MLP so its fixed-point SDNN uses the integer ranges well.

ReLU is positively homogeneous, so multiplying a hidden layer's weights and bias by S_l (and dividing the next
layer's weights by S_l) leaves the function unchanged. The network also sees ``input_gain * obs`` (W1 divided
by the gain), which spends more of the input neuron's 1/64 resolution on the observation. The output layer is
scaled per action and carries no bias; both are undone on the host::

    u   = c * x                         (quantize_observation)
    h1' = relu((S1 / c) W1 u + S1 b1)   = S1 h1
    h2' = relu((S2 / S1) W2 h1' + S2 b2) = S2 h2
    y_j = (S3_j / S2) W3_j h2'          = S3_j (W3 h2)_j
    a_j = y_j / S3_j + b3_j             (dequantize_action)

Each scale is made as large as the limits allow, layer by layer, because larger activations make the fixed
thresholds, the 1/32 bias steps and the 1/4096 message steps relatively finer, and larger weights use more of
the 8-bit range. The limits are: weights and hidden biases within +-3.97 (8 bit), and on the calibration
observations states (|sigma|, activations) within ``state_target`` of the 24-bit limit 32 and per-step
activation changes within ``message_target`` of the 16-bit limit 8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.errors import NetxError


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
    """S_l of each hidden layer's activation."""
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


def choose_scales(
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    obs: np.ndarray,
    limits: ScaleLimits | None = None,
    input_gain: float | None = None,
) -> Scales:
    """Largest scales within ``limits`` on the calibration observations ``obs`` (n, n_in), layer by layer."""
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

    if input_gain is None:
        input_gain = min(
            limits.max_input_gain,
            bound(np.abs(obs).max(), limits.state_target),
            bound(step_change(obs), limits.message_target),
        )
    if not np.isfinite(input_gain) or input_gain <= 0:
        raise NetxError(f"input gain {input_gain} is not a positive number")

    hidden, prev = [], input_gain
    for w, b, z in zip(weights[:-1], biases[:-1], pre[:-1], strict=False):
        h = np.maximum(z, 0.0)
        s = min(
            prev * bound(np.abs(w).max(), limits.weight),
            bound(np.abs(b).max(), limits.weight),
            bound(max(np.abs(z - b).max(), h.max()), limits.state_target),  # sigma and act are both states
            bound(step_change(h), limits.message_target),
        )
        hidden.append(float(s))
        prev = s
    w_out, z_out = weights[-1], pre[-1]
    output = np.array(
        [
            min(
                prev * bound(np.abs(w_out[j]).max(), limits.weight),
                bound(np.abs(z_out[:, j]).max(), limits.state_target),
            )
            for j in range(w_out.shape[0])
        ]
    )
    output[~np.isfinite(output)] = 1.0  # an action whose row is all zero: any scale works
    return Scales(input_gain=float(input_gain), hidden=tuple(hidden), output=output)


def apply_scales(
    weights: list[np.ndarray], biases: list[np.ndarray], scales: Scales
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Scaled weights and hidden biases (the output bias is left to the host, see ``Scales``)."""
    prev = scales.input_gain
    new_w, new_b = [], []
    for w, b, s in zip(weights[:-1], biases[:-1], scales.hidden, strict=False):
        new_w.append(w * (s / prev))
        new_b.append(b * s)
        prev = s
    new_w.append(weights[-1] * (scales.output[:, None] / prev))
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
