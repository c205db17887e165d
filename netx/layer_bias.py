"""Bias correction of the hidden layers: each neuron's mean input, with 8-bit weights, kept at the float network's.

Post-training quantization's bias correction, layer by layer. On the fit observations x (saturated and times
the input gains, as the input layer receives them), for hidden layer l = 1 .. L-1 of the scaled network::

    h_0 = x,   h'_0 = rint(64 x) / 64                  # the input layer's own rounding
    z_l = W_l h_{l-1} + b_l                            # the scaled float network
    b'_l = mean(z_l) - mean(q(W_l) h'_{l-1})           # per neuron, over the fit observations
    h_l = relu(z_l),   h'_l = relu(q(W_l) h'_{l-1} + q(b'_l))

with q the file's 8-bit rounding (``fixed_point.quantize_8bit``) and b'_l clipped to the range the scale stage
kept the biases in. Rounding every weight leaves an offset in each neuron's mean input (a sum of many rounding
errors, each times an input that is mostly of one sign); the bias takes it out, given the rounded layers before
it. The output layer's offset is the host's (``output_bias.correct_bias``), measured on the emulator.
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.rescale import float_layers


def corrected_biases(
    weights: list[np.ndarray], biases: list[np.ndarray], x: np.ndarray, limit: float
) -> list[np.ndarray]:
    """The hidden biases b'_l above for the scaled ``weights`` (L of them) and hidden ``biases`` (L - 1), on
    the input layer's values ``x`` (n, n_in); each within +-``limit``."""
    step = 1 << fp.INPUT_EXP
    h_q = np.rint(np.asarray(x, dtype=np.float64) * step) / step
    out = []
    for w, z in zip(weights, float_layers(weights, biases, x), strict=False):  # the hidden layers' z_l
        z_q = h_q @ fp.quantize_8bit(np.asarray(w, dtype=np.float64)).T
        corrected = np.clip(z.mean(axis=0) - z_q.mean(axis=0), -limit, limit)
        out.append(corrected)
        h_q = np.maximum(z_q + fp.quantize_8bit(corrected), 0.0)
    return out
