"""Stand-in for lava-loihi's embedded-CPU model base classes (tests only)."""

from lava.magma.core.model.model import AbstractProcessModel


class AbstractCProcessModel(AbstractProcessModel):
    pass


class CLoihiProcessModel(AbstractCProcessModel):
    """What ``Loihi2HwCfg`` takes for a process on the chip's embedded CPUs."""
