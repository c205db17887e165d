"""CPU model of the quantize adapter."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.processes.quantize.process import Quantize


@implements(proc=Quantize, protocol=LoihiProtocol)
@requires(CPU)
class PyQuantizeModel(PyLoihiProcessModel):
    """Untagged, so it is selected under any ``select_tag``.

    Two shortcuts keep a held observation cheap, both the process's equations exactly: the encoding ``q`` of
    the last step is reused while the observation and ``codec.encode_key(t)`` (dither sign, ramp factor) are
    unchanged; and with ``q`` unchanged (so ``act = q << 12``) and no residue entry at or beyond ``vth``, the
    Delta encoder's ``s`` is zero everywhere, so it sends zeros and its state stays as it is.
    """

    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    saturated: np.ndarray = LavaPyType(np.ndarray, int)
    messages_saturated: np.ndarray = LavaPyType(np.ndarray, int)
    act: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)
    residue: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=24)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        self.codec = proc_params["codec"]
        self.delta_encode = proc_params["delta_encode"]
        self.vth = np.int32(proc_params["vth"])
        self._key = None
        self._q, self._n_sat = None, 0
        self._zeros = np.zeros(proc_params["shape"], np.int32)

    def run_spk(self) -> None:
        x = self.inp.recv()
        t = self.time_step  # one episode per run: t counts from 1
        key = (x.tobytes(), self.codec.encode_key(t))
        held = key == self._key
        if not held:
            if not np.isfinite(x).all():
                raise ValueError(
                    f"non-finite observation at Lava step {t}: entries "
                    f"{np.flatnonzero(~np.isfinite(x)).tolist()} of {np.array2string(x, precision=3)}"
                )
            self._q, self._n_sat = self.codec.encode(x, t)
            self._key = key
        self.saturated[0] += self._n_sat
        if not self.delta_encode:
            self.out.send(self._q)
            return
        if held and self._silent():
            self.out.send(self._zeros)
            return
        message, self.act, self.residue, n_msg = self.codec.delta_encode(
            self._q, self.act, self.residue, self.vth
        )
        self.messages_saturated[0] += n_msg
        self.out.send(message)

    def _silent(self) -> bool:
        """No residue entry would be sent: every |residue| < vth, or, with vth = 0, every residue zero."""
        if self.vth > 0:
            return bool(np.abs(self.residue).max() < self.vth)
        return not self.residue.any()
