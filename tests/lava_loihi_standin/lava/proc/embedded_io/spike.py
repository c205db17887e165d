"""Stand-in for lava-loihi's host <-> chip spike adapters (tests only).

``PyToNxAdapter`` / ``PyToN3ConvAdapter`` pass graded messages to the "chip" and refuse any that does not fit
``num_message_bits`` signed bits; ``NxToPyAdapter`` hands the chip's values back as the chip's output words,
unsigned ``num_message_bits``-bit integers, which the host must sign-extend.
"""

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

BUILT = []
"""Every adapter built, in order (the test reads what the project asked for)."""


class _Adapter(AbstractProcess):
    def __init__(self, *, shape, num_message_bits=0, spike_exp=0, compression=None, **kwargs):
        super().__init__(shape=tuple(shape), num_message_bits=int(num_message_bits), spike_exp=int(spike_exp))
        self.inp = InPort(shape=tuple(shape))
        self.out = OutPort(shape=tuple(shape))
        BUILT.append(self)


class PyToNxAdapter(_Adapter):
    """Host -> chip, Dense input."""


class PyToN3ConvAdapter(_Adapter):
    """Host -> chip, convolutional input."""


class NxToPyAdapter(_Adapter):
    """Chip -> host."""


class _ToChip(PyLoihiProcessModel):
    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32)

    def run_spk(self):
        x = self.inp.recv()
        bits = self.proc_params["num_message_bits"]
        if bits and ((x < -(1 << (bits - 1))) | (x >= 1 << (bits - 1))).any():
            raise ValueError(f"a message beyond {bits} bits reached the chip: {x}")
        self.out.send(x)


@implements(proc=PyToNxAdapter, protocol=LoihiProtocol)
@requires(CPU)
class PyToNxAdapterModel(_ToChip):
    pass


@implements(proc=PyToN3ConvAdapter, protocol=LoihiProtocol)
@requires(CPU)
class PyToN3ConvAdapterModel(_ToChip):
    pass


@implements(proc=NxToPyAdapter, protocol=LoihiProtocol)
@requires(CPU)
class NxToPyAdapterModel(PyLoihiProcessModel):
    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32)

    def run_spk(self):
        bits = self.proc_params["num_message_bits"] or 32
        self.out.send(np.bitwise_and(self.inp.recv().astype(np.int64), (1 << bits) - 1).astype(np.int32))
