"""Float observations -> the integers the SDNN's input layer takes."""

from __future__ import annotations

from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var


class Quantize(AbstractProcess):
    """Scale, round and saturate observations for the input Delta neuron, or delta-encode them on the host.

    Dynamics per Lava time step (``neuroflyer.netx.fixed_point.quantize_observation``)::

        x = inp.recv()                              # float observation; non-finite values raise
        x = x + dither * (-1)**c * DITHER_SIGNS     # the host's dither at control step c = max(t - 1 - P, 0) // K
        saturated += count(|x| > obs_limit)         # counted, then (where obs_limit > 0)
        x = clip(x, +-obs_limit)                    # the host's saturation, before the gain
        x = x * min(1, t / ramp_steps)              # start-up ramp at Lava step t (1-based), if any
        q = round(input_gain * x * 2**6)            # the units of the Delta neuron's a_in
        saturated += count(|q| > INPUT_INT_LIMIT)   # counted, then
        q = clip(q, +-INPUT_INT_LIMIT)              # 2047 keeps (q << 12) inside Loihi 2's 24-bit state

    With ``delta_encode`` (Loihi 2, where netx's Input block is skipped and the first Dense receives graded
    spikes from the host) the model then runs the Input block's Delta neuron itself, the arithmetic of lava
    0.10.0's ``PyDeltaModelFixed`` (state_exp = spike_exp = 6), with Loihi 2's 16-bit messages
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
    shape : tuple
        Observation shape, (12,).
    input_gain : float
        The network sees input_gain * obs (the netx file's metadata).
    dither : float
        Amplitude of the host's dither (``neuroflyer.netx.dither``); 0: none.
    steps_per_control : int
        K, Lava steps per control step (the dither flips once per control step).
    obs_limit : float
        The host saturates |obs| here before the gain (the netx file's metadata); 0: only at the input
        neuron's 12-bit point.
    delta_encode : bool
        Send Delta-encoded graded spikes instead of q.
    vth : int
        The Input block's threshold in state units (vThMant << 12); used with ``delta_encode``.
    ramp_steps : int
        Start-up ramp length in Lava steps (``neuroflyer.netx.startup_ramp``); 0: none.
    preroll_steps : int
        P, Lava steps before the first control step (the ramp's, pre-rolled); they belong to control step 0.
    """

    def __init__(
        self,
        *,
        shape: tuple[int, ...] = (12,),
        input_gain: float,
        obs_limit: float = 0.0,
        dither: float = 0.0,
        steps_per_control: int = 1,
        delta_encode: bool = False,
        vth: int = 0,
        ramp_steps: int = 0,
        preroll_steps: int = 0,
        name: str | None = None,
    ) -> None:
        super().__init__(
            shape=tuple(shape),
            input_gain=float(input_gain),
            obs_limit=float(obs_limit),
            dither=float(dither),
            steps_per_control=int(steps_per_control),
            delta_encode=bool(delta_encode),
            vth=int(vth),
            ramp_steps=int(ramp_steps),
            preroll_steps=int(preroll_steps),
            name=name,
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
        """Delta encoder: messages beyond 16 bits, saturated there (the rest is kept in the residue)."""

    @property
    def shape(self) -> tuple[int, ...]:
        return self.proc_params["shape"]
