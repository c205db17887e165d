"""Stand-in neurocore model of ``Conv`` (tests only): lava 0.10.0's fixed-point CPU model, marked as a neurocore
model so that ``Loihi2HwCfg`` selects it as it would select lava-loihi's (lava-dl's PilotNet hardware test)."""

from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.nc.model import AbstractNcProcessModel
from lava.magma.core.resources import Loihi2NeuroCore
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol
from lava.proc.conv.models import PyConvModelFixed
from lava.proc.conv.process import Conv


@implements(proc=Conv, protocol=LoihiProtocol)
@requires(Loihi2NeuroCore)
class NcModelConv(PyConvModelFixed, AbstractNcProcessModel):
    pass
