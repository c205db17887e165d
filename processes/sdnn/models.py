"""The SDNN process's two models: the whole network in one CPU process, and netx's blocks (the chip's)."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires, tag
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.model.sub.model import AbstractSubProcessModel
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.processes.sdnn.process import COUNT_VARS, STATE_FIELDS, Sdnn, state_var_names


@implements(proc=Sdnn, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PySdnnModel(PyLoihiProcessModel):
    """Every block of the network in this one OS process: each Lava step is one ``Emulator.step`` (batch 1),
    the bit-exact arithmetic of lava 0.10.0's ``fixed_pt`` models of netx's blocks, after which every state
    and count Var is written from the emulator (``layer_states``, ``activity_totals``, ``limit_violations``)."""

    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        from neuroflyer.netx.emulator import Emulator
        from neuroflyer.netx.emulator_counts import layer_names
        from neuroflyer.netx.network import load_network

        net = load_network(proc_params["net_config"], first_layer=proc_params["skip_layers"])
        self.emulator = Emulator(net, batch=1, sigma_delta=proc_params["sigma_delta"])
        self._state_vars = [
            [f"{field}_{label}" for field in STATE_FIELDS[layer.neuron]]
            for label, layer in zip(layer_names(net), net.layers, strict=True)
        ]

    def run_spk(self) -> None:
        self.out.send(self.emulator.step(self.inp.recv()[None])[0])
        emu = self.emulator
        for names, state in zip(self._state_vars, emu.layer_states(), strict=True):
            for name, value in zip(names, state.values(), strict=True):
                getattr(self, name)[:] = value
        self.messages[:], self.synops[:] = emu.activity_totals()
        limits = emu.limit_violations()
        self.messages_over_16bit[:] = limits.messages[:, 0]
        self.states_over_24bit[:] = limits.states[:, 0]


# Lava pairs each of the process's Vars with the model attribute of its name; these are Sdnn's fixed names.
for _name in state_var_names():
    setattr(PySdnnModel, _name, LavaPyType(np.ndarray, np.int32, precision=24))
for _name in COUNT_VARS:
    setattr(PySdnnModel, _name, LavaPyType(np.ndarray, np.int64))


@implements(proc=Sdnn, protocol=LoihiProtocol)
class SdnnNetxModel(AbstractSubProcessModel):
    """lava-dl's ``netx.hdf5.Network(net_config, skip_layers)``: one Dense and one neuron process per layer,
    which lava's CPU models run under ``Loihi2SimCfg`` and lava-loihi maps onto neurocores under ``Loihi2HwCfg``.
    ``inp`` feeds ``net.inp`` (the first Dense) or, with the Input block kept, that block's Delta neuron (netx
    leaves the block's own port unconnected; ``neuroflyer.compat.lava_dl.delta_input``). The blocks' Dense and
    neuron processes are this model's sub-processes (``neuroflyer.compat.lava_dl.leaf_processes``). Each layer's
    state Vars alias its neuron process's Vars of the same names; the count Vars (``COUNT_VARS``) alias
    nothing, since netx's blocks count nothing, so they cannot be read under this model."""

    def __init__(self, proc: Sdnn) -> None:
        from neuroflyer.compat import lava_dl
        from neuroflyer.netx.network import has_delta_input

        path, skip = proc.proc_params["net_config"], proc.proc_params["skip_layers"]
        self.net = lava_dl.import_netx().hdf5.Network(net_config=path, skip_layers=skip)
        lava_dl.close(self.net)  # every block holds its parameters now; an open file could not be rewritten
        proc.inp.connect(
            lava_dl.delta_input(self.net) if skip == 0 and has_delta_input(path) else self.net.inp
        )
        self.net.out.connect(proc.out)
        for name, leaf in lava_dl.leaf_processes(self.net).items():
            setattr(self, name, leaf)  # the compiler finds sub-processes among the model's attributes
        neurons = lava_dl.block_neurons(self.net)
        for label, neuron in zip(proc.layer_names, neurons, strict=True):
            for field, var in proc.state_vars(label).items():
                var.alias(getattr(neuron, field))
