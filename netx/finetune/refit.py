"""The finetune stage's refit: each hidden neuron's scale shrunk, by ReLU homogeneity, until its largest state
and message on the episodes trained on are within the fine-tuning targets.

For hidden neuron j of layer k with largest |sigma_j| = S_j and |message_j| = M_j (``ChipSdnn``'s exact pass,
every Lava step of every episode) and targets S, M (``finetune_margin`` times the 24-/16-bit limits)::

    r_j = max(1, S_j / S, M_j / M)
    W_k[j, :] /= r_j    b_k[j] /= r_j    W_{k+1}[:, j] *= r_j

The float network is unchanged (relu(x / r) r = relu(x)); neuron j's sigma, act and messages shrink by r_j,
the next layer's sigma is kept. The output layer's sigma y_i (a state too) is refit with the host's output
scale, which divides it back::

    r_i = max(1, max |y_i| / S)    W_L[i, :] /= r_i    output_scale_i /= r_i

What moves is the 8-bit rounding of the weights touched (a grown weight beyond the 8-bit range clamps) and
neuron j's dead band relative to its activation (the layer's threshold is kept), which the next round's
training sees. Layers are refit in order, so a later layer is measured with the earlier ones already refit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from neuroflyer.netx.finetune.chip_model import ChipSdnn

REFIT_CHUNK = 4
"""Episodes per pass of the chip model while measuring (bounds the memory of long episodes)."""


def neuron_peaks(model: ChipSdnn, x: torch.Tensor) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per hidden layer, each neuron's largest |sigma| and |message| over the input integers ``x`` (E, T, n_in);
    last, the output layer's largest |y| per output (and zeros: it sends no message)."""
    peaks = None
    with torch.no_grad():
        for idx in torch.arange(len(x)).split(REFIT_CHUNK):
            out = model(x[idx])
            now = [
                (s.abs().amax(dim=(0, 1)).numpy(), m.abs().amax(dim=(0, 1)).numpy())
                for s, m in zip(out["sigmas"], out["msgs"], strict=True)
            ]
            y = out["y"].abs().amax(dim=(0, 1)).numpy()
            now.append((y, np.zeros_like(y)))
            peaks = (
                now
                if peaks is None
                else [(np.maximum(a, c), np.maximum(b, d)) for (a, b), (c, d) in zip(peaks, now, strict=True)]
            )
    return peaks


def refit(model: ChipSdnn, x: torch.Tensor, state_target: float, message_target: float) -> list[int]:
    """Shrink ``model``'s hidden neurons and outputs in place (module docstring) on ``x``; the neurons shrunk per
    layer, the output layer's last."""
    shrunk, peaks = [], None
    for k in range(len(model.weights)):
        peaks = peaks or neuron_peaks(model, x)  # measured again only after a layer was shrunk
        sigma, msg = peaks[k]
        r = np.maximum(1.0, np.maximum(sigma / state_target, msg / message_target))
        shrunk.append(int((r > 1.0).sum()))
        if not shrunk[-1]:
            continue
        peaks = None
        ratio = torch.from_numpy(r)
        with torch.no_grad():
            model.weights[k].div_(ratio[:, None])
            if k < len(model.biases):
                model.biases[k].div_(ratio)
                model.weights[k + 1].mul_(ratio[None, :])
            else:
                model.output_scale.div_(ratio)
                codec = model.p.codec  # a new ChipParams: the one the model started from stays round 0's
                scale = np.asarray(codec.output_scale) / r
                model.p = dataclasses.replace(model.p, codec=codec.replace(output_scale=scale))
    return shrunk
