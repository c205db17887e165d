"""Stand-in neurocore models of ``SigmaDelta`` and ``Sigma`` (tests only): lava 0.10.0's stock fixed-point CPU
models, marked as neurocore models so that ``Loihi2HwCfg`` selects them as it would select lava-loihi's."""

from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.nc.model import AbstractNcProcessModel
from lava.magma.core.resources import Loihi2NeuroCore
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol
from lava.proc.sdn.models import PySigmaDeltaModelFixed, PySigmaModelFixed
from lava.proc.sdn.process import Sigma, SigmaDelta


@implements(proc=SigmaDelta, protocol=LoihiProtocol)
@requires(Loihi2NeuroCore)
class NcModelSigmaDelta(PySigmaDeltaModelFixed, AbstractNcProcessModel):
    pass


@implements(proc=Sigma, protocol=LoihiProtocol)
@requires(Loihi2NeuroCore)
class NcModelSigma(PySigmaModelFixed, AbstractNcProcessModel):
    pass
