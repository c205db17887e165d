"""CPU model of the dequantize adapter."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.netx import fixed_point as fp
from neuroflyer.processes.dequantize.process import Dequantize


@implements(proc=Dequantize, protocol=LoihiProtocol)
@requires(CPU)
class PyDequantizeModel(PyLoihiProcessModel):
    """Untagged, so it is selected under any ``select_tag``. An output equal to the last step's decodes to the
    same action and counts (the decoding holds no state), so it is decoded once."""

    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    saturated: np.ndarray = LavaPyType(np.ndarray, int)
    overflow: np.ndarray = LavaPyType(np.ndarray, int)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        self.codec = proc_params["codec"]
        self.chip_words = proc_params["sign_extend"]
        self._key, self._last = None, None

    def run_spk(self) -> None:
        y_int = self.inp.recv()
        key = y_int.tobytes()
        if key != self._key:
            y = fp.output_to_float(y_int, chip_words=self.chip_words)
            overflow = int(np.count_nonzero((y < -fp.STATE_LIMIT) | (y >= fp.STATE_LIMIT)))
            action = self.codec.action(y)
            self._key, self._last = key, (action, overflow, int(np.count_nonzero(np.abs(action) >= 1.0)))
        action, overflow, saturated = self._last
        self.overflow[0] += overflow
        self.saturated[0] += saturated
        self.out.send(action)
