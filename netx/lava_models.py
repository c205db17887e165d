"""Lava ProcessModels the project selects in place of lava 0.10.0's own.

Select them through ``exception_proc_model_map`` (``neuroflyer.netx.run_config.sim_config`` does, for
``--sigma-delta corrected``); they carry the ``fixed_pt`` tag so ``Loihi2SimCfg(select_tag='fixed_pt')`` accepts
them. The default, ``chip``, keeps lava 0.10.0's stock models (which reproduce lava-dl's hardware-test ground truth).
"""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires, tag
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol
from lava.proc.sdn.models import AbstractSigmaDeltaModel
from lava.proc.sdn.process import SigmaDelta


@implements(proc=SigmaDelta, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PySigmaDeltaModelFixedCorrected(AbstractSigmaDeltaModel):
    """Fixed-point SigmaDelta without lava 0.10.0's floor drift.

    The stock model sends ``s >> state_exp`` but keeps only ``delta - s`` as residue, so the low bits cut by
    the shift are lost every time a neuron fires and the receiver's reconstruction drifts down. Here those
    bits stay in the residue and are sent later. This is the behaviour of upstream's model of the same name
    (lava PR #875, after 0.10.0), written in residue form: ``residue`` equals upstream's
    ``act_new - act_sent`` at every step, so the spikes are identical, while ``act`` keeps its stock meaning
    (the current activation).

    Dynamics (all int32, states in 2**(spike_exp + state_exp) units)::

        sigma   = sigma + a_in
        act_new = relu(sigma + bias)
        delta   = act_new - act + residue
        s       = delta if |delta| >= vth else 0
        s_out   = s >> state_exp                   # sent
        residue = delta - (s_out << state_exp)     # stock: delta - s
        act     = act_new
    """

    a_in = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    s_out = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)

    vth: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)
    sigma: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)
    act: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)
    residue: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)
    error: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)
    bias: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=16)

    spike_exp: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=3)
    state_exp: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=3)
    cum_error: np.ndarray = LavaPyType(np.ndarray, bool, precision=1)

    def run_spk(self) -> None:
        if self.cum_error.any():
            # netx never builds cum_error SigmaDelta; the corrected residue is not defined for it.
            raise NotImplementedError("PySigmaDeltaModelFixedCorrected does not implement cum_error")
        self.sigma = self.sigma_dynamics(self.a_in.recv())
        act_new = self.activation_dynamics(self.sigma)
        delta = act_new - self.act + self.residue
        s_scaled = np.where(np.abs(delta) >= self.vth, delta, 0)
        s_out = np.right_shift(s_scaled, self.state_exp)
        self.residue = delta - np.left_shift(s_out, self.state_exp)
        self.act = act_new
        self.s_out.send(s_out)
