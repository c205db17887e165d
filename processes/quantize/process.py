"""Float observations -> the integers the SDNN's input layer takes."""

from __future__ import annotations

from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var


class Quantize(AbstractProcess):
    """The host codec's encoding of observations for the input Delta neuron, or Delta-encoded on the host.

    Dynamics per Lava time step t = 1, 2, ... (one episode per run; ``neuroflyer.netx.host.HostCodec``)::

        x = inp.recv()                              # float observation; non-finite values raise
        q, n = codec.encode(x, t)                   # dither, saturation, ramp, gain, rounding, 12-bit clip
        saturated += n

    With ``delta_encode`` (Loihi 2, where netx's Input block is skipped and the first Dense receives graded
    spikes from the host) the model then runs the Input block's Delta neuron itself, the arithmetic of lava
    0.10.0's ``PyDeltaModelFixed`` (state_exp = spike_exp = 6), with messages of ``codec.message_bits``
    (``neuroflyer.netx.fixed_point.delta_encode``)::

        a       = q << 12
        delta   = a - act + residue
        s       = delta if |delta| >= vth else 0
        m       = clip(s >> 6, -2**15, 2**15 - 1)   # a message beyond 16 bits is saturated and counted
        messages_saturated += count(m != s >> 6)
        residue = delta - (m << 6) - (s & 63)       # what m could not carry is sent later; stock otherwise
        act     = a
        out.send(m)                                 # graded spikes, x * 2**12

    Otherwise ``out`` sends q, to be connected to ``net.in_layer.neuron.a_in``.

    Parameters
    ----------
    codec : HostCodec
        The netx file's host settings (``SdnnMetadata.codec``).
    shape : tuple
        Observation shape, (obs_dim,).
    delta_encode : bool
        Send Delta-encoded graded spikes instead of q.
    vth : int
        The Input block's threshold in state units (vThMant << 12); used with ``delta_encode``.
    """

    def __init__(
        self,
        *,
        codec,
        shape: tuple[int, ...],
        delta_encode: bool = False,
        vth: int = 0,
        name: str | None = None,
    ) -> None:
        super().__init__(
            shape=tuple(shape), codec=codec, delta_encode=bool(delta_encode), vth=int(vth), name=name
        )
        self.inp = InPort(shape=shape)
        self.out = OutPort(shape=shape)
        self.saturated = Var(shape=(1,), init=0)
        """Observation entries saturated (at ``obs_limit`` or ``fixed_point.INPUT_INT_LIMIT``) so far."""
        self.act = Var(shape=shape, init=0)
        """Delta encoder: the last encoded value (state units)."""
        self.residue = Var(shape=shape, init=0)
        """Delta encoder: change not yet sent (state units)."""
        self.messages_saturated = Var(shape=(1,), init=0)
        """Delta encoder: messages beyond their width, saturated there (the rest is kept in the residue)."""

    @property
    def shape(self) -> tuple[int, ...]:
        return self.proc_params["shape"]
