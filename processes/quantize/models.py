"""CPU model of the quantize adapter."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.processes.quantize.process import Quantize


@implements(proc=Quantize, protocol=LoihiProtocol)
@requires(CPU)
class PyQuantizeModel(PyLoihiProcessModel):
    """Untagged, so it is selected under any ``select_tag``."""

    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    saturated: np.ndarray = LavaPyType(np.ndarray, int)
    messages_saturated: np.ndarray = LavaPyType(np.ndarray, int)
    act: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)
    residue: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        self.codec = proc_params["codec"]
        self.delta_encode = proc_params["delta_encode"]
        self.vth = np.int32(proc_params["vth"])

    def run_spk(self) -> None:
        x = self.inp.recv()
        if not np.isfinite(x).all():
            raise ValueError(
                f"non-finite observation at Lava step {self.time_step}: entries "
                f"{np.flatnonzero(~np.isfinite(x)).tolist()} of {np.array2string(x, precision=3)}"
            )
        q, n_sat = self.codec.encode(x, self.time_step)  # one episode per run: t counts from 1
        self.saturated[0] += n_sat
        if not self.delta_encode:
            self.out.send(q)
            return
        message, self.act, self.residue, n_msg = self.codec.delta_encode(q, self.act, self.residue, self.vth)
        self.messages_saturated[0] += n_msg
        self.out.send(message)
