"""The trim stage: the host's output bias, so the SDNN's pre-head action matches the ANN's where it matters.

::

    trim             b' = a_ann(0) - y(0) / output_scale             y(0): the Sigma's output holding obs = 0
    bias correction  b' = mean(a_ann) - mean(y) / output_scale       over the fit episodes, flown open loop

Either is host arithmetic on an ordinary netx file: the chip computes the same.
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import NetxNetwork

TRIM_CONTROL_STEPS = 50
"""Control steps the network holds obs = 0 before the trim reads its output (it is steady long before); even,
so the host's dither has flipped back to its first sign. Under the dither the neurons near their thresholds
keep sending, and the stock model's truncation of each message moves the output a little with every one, so
there the trim holds at this point of the hold, and fine-tuning learns the output bias over whole episodes."""


def trim(net: NetxNetwork, meta: SdnnMetadata, ann_at_zero: np.ndarray, sigma_delta: str) -> HostCodec:
    """The trim stage: the codec with the output bias that makes the SDNN's pre-head action at obs = 0 equal
    ``ann_at_zero`` (``models.trim.bias_for``), its output read at the last Lava step of a control step after
    ``TRIM_CONTROL_STEPS``, averaged over the two signs of the dither (equal without one)."""
    from neuroflyer.models.trim import bias_for
    from neuroflyer.netx.emulator import Emulator

    emu = Emulator(net, batch=1, sigma_delta=sigma_delta, meta=meta, counting=False)
    zero = np.zeros((1, meta.obs_dim))
    for _ in range(TRIM_CONTROL_STEPS):
        emu.act(zero)
    y = [fp.output_to_float(emu.control_output(zero))[0] for _ in range(2)]
    return meta.codec.replace(output_bias=bias_for(ann_at_zero, np.mean(y, axis=0), meta.codec.output_scale))


def correct_bias(
    net: NetxNetwork, meta: SdnnMetadata, episodes: np.ndarray, ann_pre: np.ndarray, sigma_delta: str
) -> HostCodec:
    """The bias-correction stage: the codec with the output bias that makes the SDNN's mean pre-head action
    over ``episodes`` (E, T, n_in), flown open loop from a fresh start, the ANN's mean ``ann_pre`` (E, T, n_out)::

        b' = mean(ann_pre) - mean(y) / output_scale        y: the Sigma's output at each control step's end
    """
    from neuroflyer.models.trim import bias_for
    from neuroflyer.netx.emulator import Emulator

    emu = Emulator(net, batch=len(episodes), sigma_delta=sigma_delta, meta=meta, counting=False)
    y = [fp.output_to_float(emu.control_output(episodes[:, t])) for t in range(episodes.shape[1])]
    mean_y = np.mean(y, axis=(0, 1))
    return meta.codec.replace(
        output_bias=bias_for(ann_pre.mean(axis=(0, 1)), mean_y, meta.codec.output_scale)
    )
