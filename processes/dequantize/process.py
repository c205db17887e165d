"""The SDNN's output integers -> float actions."""

from __future__ import annotations

import numpy as np
from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var


class Dequantize(AbstractProcess):
    """Decode the final Sigma layer's state into actions in [-1, 1].

    Dynamics per Lava time step (``neuroflyer.netx.fixed_point.dequantize_action``)::

        y = inp.recv() / 2**18                      # int, y * 2**18; on Loihi 2, whose output words are
                                                    # unsigned 24 bit, sign-extended first: lava-dl's
                                                    # netx.modules.Dequantize(18, num_raw_bits=24) does both
        overflow += count(|y| >= 32)                # 2**23 / 2**18: would wrap on Loihi 2 (the CPU keeps int32)
        a = y / output_scale + output_bias          # undo the conversion's per-action scale; add the bias
        saturated += count(|a| >= 1)                # clipped at the actuator limit, counted
        out.send(clip(a, -1, 1))

    Parameters
    ----------
    shape : tuple
        Action shape, (6,).
    output_scale : array
        Per-action factor of the exported output layer (the netx file's metadata).
    output_bias : array
        Per-action bias of the actor's last Linear (netx's Sigma layer has none).
    sign_extend : bool
        Sign-extend 24-bit words first (outputs read back from Loihi 2).
    """

    def __init__(
        self,
        *,
        shape: tuple[int, ...] = (6,),
        output_scale: np.ndarray,
        output_bias: np.ndarray,
        sign_extend: bool = False,
        name: str | None = None,
    ) -> None:
        scale = np.broadcast_to(np.asarray(output_scale, dtype=np.float64), shape).copy()
        bias = np.broadcast_to(np.asarray(output_bias, dtype=np.float64), shape).copy()
        if not (np.isfinite(scale).all() and np.isfinite(bias).all()) or (scale == 0).any():
            raise ValueError(f"output_scale {scale} / output_bias {bias} must be finite, the scale nonzero")
        if sign_extend:
            # lava-dl's decoder, imported here so the forked model process inherits it instead of importing it.
            from neuroflyer.netx.fixed_point import chip_dequantizer

            chip_dequantizer()
        super().__init__(
            shape=tuple(shape), output_scale=scale, output_bias=bias, sign_extend=bool(sign_extend), name=name
        )
        self.inp = InPort(shape=shape)
        self.out = OutPort(shape=shape)
        self.saturated = Var(shape=(1,), init=0)
        """Action entries that reached the [-1, 1] limit (and were clipped there) so far."""
        self.overflow = Var(shape=(1,), init=0)
        """Output entries outside the signed 24-bit range so far (they would wrap on Loihi 2)."""

    @property
    def shape(self) -> tuple[int, ...]:
        return self.proc_params["shape"]
