"""The SDNN's output integers -> float actions."""

from __future__ import annotations

import numpy as np
from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var


class Dequantize(AbstractProcess):
    """Decode the final Sigma layer's state into actions in [-1, 1].

    Dynamics per Lava time step (``neuroflyer.netx.host.HostCodec.decode``)::

        y = inp.recv() / 2**18                      # int, y * 2**18; on Loihi 2, whose output words are
                                                    # unsigned 24 bit, sign-extended first: lava-dl's
                                                    # netx.modules.Dequantize(18, num_raw_bits=24) does both
        overflow += count(|y| >= 32)                # 2**23 / 2**18: would wrap on Loihi 2 (the CPU keeps int32)
        a = y / output_scale + output_bias          # undo the conversion's per-action scale; add the bias
        saturated += count(|a| >= 1)                # clipped at the actuator limit, counted
        out.send(clip(a, -1, 1))

    Parameters
    ----------
    codec : HostCodec
        The netx file's host settings (``SdnnMetadata.codec``): the output scale and bias; the action shape
        is the output scale's.
    sign_extend : bool
        Sign-extend 24-bit words first (outputs read back from Loihi 2).
    """

    def __init__(self, *, codec, sign_extend: bool = False, name: str | None = None) -> None:
        scale, bias = codec.output_scale, codec.output_bias
        if not (np.isfinite(scale).all() and np.isfinite(bias).all()) or (scale == 0).any():
            raise ValueError(f"output_scale {scale} / output_bias {bias} must be finite, the scale nonzero")
        if scale.shape != bias.shape:
            raise ValueError(f"output_scale {scale.shape} and output_bias {bias.shape} differ in shape")
        if sign_extend:
            # lava-dl's decoder, imported here so the forked model process inherits it instead of importing it.
            from neuroflyer.netx.fixed_point import chip_dequantizer

            chip_dequantizer()
        shape = scale.shape
        super().__init__(shape=shape, codec=codec, sign_extend=bool(sign_extend), name=name)
        self.inp = InPort(shape=shape)
        self.out = OutPort(shape=shape)
        self.saturated = Var(shape=(1,), init=0)
        """Action entries that reached the [-1, 1] limit (and were clipped there) so far."""
        self.overflow = Var(shape=(1,), init=0)
        """Output entries outside the signed 24-bit range so far (they would wrap on Loihi 2)."""

    @property
    def shape(self) -> tuple[int, ...]:
        return self.proc_params["shape"]
