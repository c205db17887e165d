"""CPU model of the ring node."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.processes.ring.process import RingNode


@implements(proc=RingNode, protocol=LoihiProtocol)
@requires(CPU)
class PyRingNodeModel(PyLoihiProcessModel):
    """Untagged, so it is selected under any ``select_tag``."""

    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        self.leader = proc_params["leader"]
        self.x = np.zeros(proc_params["shape"])

    def run_spk(self) -> None:
        if self.leader:
            self.out.send(self.x)
            self.x = self.inp.recv()
        else:
            self.x = self.inp.recv()
            self.out.send(self.x)
