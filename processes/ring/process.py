"""A trivial process that passes a vector on: a ring of them is Lava's own floor for a graph of that many."""

from __future__ import annotations

from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess


class RingNode(AbstractProcess):
    """One node of a ring of N: no arithmetic, only Lava's per-step cost of a Python process with two ports.

    Dynamics per Lava time step (the leader sends first, as the environment process of the closed loop does, so
    the ring does not wait on itself)::

        leader:  out.send(x);  x = inp.recv()
        others:  x = inp.recv();  out.send(x)

    ``x`` starts at zero. Connect ``out`` of each node to ``inp`` of the next and the last back to the first.

    Parameters
    ----------
    shape : tuple
        The vector's shape (the closed loop's observation is (12,)).
    leader : bool
        Send before receiving (exactly one node of a ring).
    """

    def __init__(
        self, *, shape: tuple[int, ...] = (12,), leader: bool = False, name: str | None = None
    ) -> None:
        super().__init__(shape=tuple(shape), leader=bool(leader), name=name)
        self.inp = InPort(shape=shape)
        self.out = OutPort(shape=shape)
