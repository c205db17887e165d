"""Stand-in for lava-loihi's neurocore model base classes (tests only)."""

from lava.magma.core.model.model import AbstractProcessModel


class AbstractNcProcessModel(AbstractProcessModel):
    """What ``Loihi2HwCfg`` prefers for a process that runs on a Loihi 2 neurocore."""


class NcProcessModel(AbstractNcProcessModel):
    pass
