"""The 8-bit-weight float ANN: the floor that scales alone cannot beat.

Each Linear's weights are rounded to 8-bit signed integers with one scale per output neuron (the chip's
synapse width, its exponent per row)::

    s_i    = max_j |W_ij| / 127
    W'_ij  = s_i * clip(round(W_ij / s_i), -128, 127)

Biases stay float. Flying the result shows what 8-bit weights cost before any spike is sent.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

LEVELS = 127
"""Largest magnitude of a signed 8-bit weight on either side (the symmetric range)."""


def eight_bit_weights(actor: nn.Module) -> nn.Module:
    """A copy of ``actor`` with every Linear's weights rounded as above (the original is left alone)."""
    floor = copy.deepcopy(actor).eval()
    with torch.no_grad():
        for layer in floor.modules():
            if isinstance(layer, nn.Linear):
                w = layer.weight
                scale = w.abs().amax(dim=1, keepdim=True) / LEVELS
                scale = torch.where(scale > 0, scale, torch.ones_like(scale))
                w.copy_(scale * torch.clamp(torch.round(w / scale), -LEVELS - 1, LEVELS))
    return floor
