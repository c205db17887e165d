"""The output-bias trim: the host's output bias set so the SDNN holds still where the ANN does.

At the goal the observation is 0, and there the fixed-point network's steady output differs from the float
actor's by what quantization and the thresholds leave (8-bit weights, 1/32 bias steps, the residues the
thresholds hold back, the chip model's truncation). That offset is a constant force at the goal, so the robot
settles where the position error cancels it. The host adds the output bias anyway (netx's Sigma has none), so
correcting it there costs nothing on the chip.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import NetxNetwork

TRIM_CONTROL_STEPS = 50
"""Control steps the network holds obs = 0 before its output is read (it is steady long before); even, so the
host's dither (``netx.dither``) has flipped back to its first sign. Under the dither the neurons near their
thresholds keep sending, and the stock model's truncation of each message moves the output a little with every
one, so there the trim holds at this point of the hold, and fine-tuning learns the output bias over whole
episodes."""


def trimmed_output_bias(
    net: NetxNetwork, meta: SdnnMetadata, ann_at_zero: np.ndarray, sigma_delta: str
) -> np.ndarray:
    """The output bias that makes the SDNN's unclipped action at obs = 0 equal ``ann_at_zero``: its output at
    the last Lava step of a control step, averaged over the two signs of the dither (equal without one)."""
    from neuroflyer.netx.emulator import Emulator

    emu = Emulator(net, batch=1, sigma_delta=sigma_delta, meta=meta, counting=False)
    zero = np.zeros((1, meta.obs_dim))
    for _ in range(TRIM_CONTROL_STEPS):
        emu.act(zero)
    y = [fp.output_to_float(emu.control_output(zero))[0] for _ in range(2)]
    return np.asarray(ann_at_zero, dtype=np.float64) - np.mean(y, axis=0) / meta.codec.output_scale


def with_trim(
    net: NetxNetwork, meta: SdnnMetadata, ann_at_zero: np.ndarray, sigma_delta: str
) -> SdnnMetadata:
    """``meta`` with the trimmed output bias."""
    bias = trimmed_output_bias(net, meta, ann_at_zero, sigma_delta)
    return dataclasses.replace(meta, codec=meta.codec.replace(output_bias=bias))
