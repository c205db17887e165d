"""The SDNN of a netx file as one Lava process: integers in, the final Sigma's integers out, every layer's
state and the network's activity counts as Vars."""

from __future__ import annotations

from pathlib import Path

from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var

from neuroflyer.netx.emulator_counts import layer_names
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.network import DELTA, SIGMA, SIGMA_DELTA, NetxNetwork, load_network
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, check_model

MAX_HIDDEN_LAYERS = 16
"""SigmaDelta layers an ``Sdnn`` can hold: Lava gives a process model's Vars fixed names, so the process
declares ``sigma_dense1`` ... ``sigma_dense16`` (and ``act_``, ``residue_``), empty where a network has fewer."""

STATE_FIELDS = {DELTA: ("act", "residue"), SIGMA_DELTA: ("sigma", "act", "residue"), SIGMA: ("sigma",)}
"""The state Vars of each kind of layer, as lava's neuron processes name them."""

COUNT_VARS = ("messages", "synops", "messages_over_16bit", "states_over_24bit")
"""The activity and limit Vars, one entry per layer of ``Sdnn.layer_names`` (one-process model only)."""


def state_var_names() -> list[str]:
    """Every state Var an ``Sdnn`` declares, in a fixed order: ``act_input``, ``residue_input``, then
    ``sigma_denseK``, ``act_denseK``, ``residue_denseK`` for K = 1 .. ``MAX_HIDDEN_LAYERS``, ``sigma_output``."""
    names = [f"{f}_input" for f in STATE_FIELDS[DELTA]]
    for k in range(1, MAX_HIDDEN_LAYERS + 1):
        names += [f"{f}_dense{k}" for f in STATE_FIELDS[SIGMA_DELTA]]
    return [*names, "sigma_output"]


class Sdnn(AbstractProcess):
    """A netx SDNN (lava-dl's HDF5 format) from its layer ``skip_layers`` on, as one process.

    Dynamics per Lava time step t, for the blocks l = 1..L after the skipped ones (int32 throughout; states in
    units of 2**12, lava 0.10.0's ``fixed_pt`` models, ``neuroflyer.netx.emulator``)::

        s_0[t]  = inp.recv()                         # graded spikes into the first Dense (skip_layers >= 1)
        # or, skip_layers = 0 with an Input block: its Delta neuron encodes inp (x * 2**6) first:
        #   a = inp << 12;  d = a - act + res;  s = d if |d| >= vth else 0;  s_0 = s >> 6;  res = d - s;  act = a
        a_l[t]  = (W_l s_{l-1}[t-1]) shifted by weight_exp_l    # each Dense sends what it summed a step before
        sigma_l = sigma_l + a_l[t]
        SigmaDelta (l < L):
            act_new = max(sigma_l + bias_l, 0)
            delta   = act_new - act_l + residue_l
            s       = delta if |delta| >= vth_l else 0
            s_l[t]  = s >> 6
            residue_l = delta - s                    # 'corrected': delta - (s_l[t] << 6)
            act_l   = act_new
        out.send(sigma_L)                            # the final Sigma's state, y * 2**18

    The SigmaDelta arithmetic is ``sigma_delta``'s (``neuroflyer.netx.sigma_delta``: ``chip``, lava 0.10.0's
    stock model, or ``corrected``); the state starts at zero when the process is built.

    Vars, for the layers ``layer_names`` (``input`` for a kept Input block, ``dense1`` ... for the SigmaDelta
    layers, ``output`` for the Sigma), after step t: ``act_input``, ``residue_input``; ``sigma_denseK``,
    ``act_denseK``, ``residue_denseK``; ``sigma_output`` (int32, one entry per neuron; empty (0,) for a layer
    the network lacks: ``state_var_names``). Every model keeps them: the one-process model writes them each
    step, the netx expansion aliases its neuron processes' Vars of the same names. Counts since the start,
    int64, one entry per layer (``COUNT_VARS``; the one-process model only, netx's blocks count nothing)::

        messages[l]            += count(s_l[t] != 0)            # the output Sigma: n_out a step
        synops[l]              += count(s_{l-1}[t] != 0) * n_l  # the Dense's work: nonzero inputs x fan-out
        messages_over_16bit[l] += count(s_l[t] outside [-2**15, 2**15))   # a Dense fed from outside: inp too
        states_over_24bit[l]   += count(act_l, sigma_l outside [-2**23, 2**23))  # the Input block: inp << 12

    Lava's ``Monitor`` probes any of them step by step; ``.get()`` reads them after a run.

    Contract: ``inp`` has the shape of the first block's input, ``out`` that of the last block's output, both
    int32 vectors; the output at step t is the network's answer to the inputs of steps 1..t, exactly as
    netx's own blocks compute it. Its models (``models.py``): ``PySdnnModel``, the whole network in one OS
    process (the emulator; ``fixed_pt``, chosen by ``Loihi2SimCfg`` unless ``select_sub_proc_model``), and
    ``SdnnNetxModel``, the expansion into ``netx.hdf5.Network(net_config, skip_layers)``, chosen where
    ``select_sub_proc_model`` is set (``neuroflyer.netx.run_config``: ``--sdnn-model netx`` and Loihi 2).

    Parameters
    ----------
    net_config : str or Path
        The netx file; read here (``neuroflyer.netx.network.load_network``: ``NetxError`` if unusable, or with
        more than ``MAX_HIDDEN_LAYERS`` SigmaDelta layers).
    skip_layers : int
        File layers netx skips, as ``netx.hdf5.Network(skip_layers=...)``: 1 drops the Input block, so the host
        sends the first Dense its messages (the chip's graph); 0 feeds ``inp`` into the Input block's neuron.
    sigma_delta : str
        The SigmaDelta model of ``PySdnnModel`` (``chip`` or ``corrected``); the netx expansion runs whatever
        model the run configuration selects for lava's ``SigmaDelta``.
    network : NetxNetwork, optional
        The file's network from ``skip_layers`` on where the caller already read it (the closed loop does);
        None: read here.
    """

    def __init__(
        self,
        *,
        net_config: str | Path,
        skip_layers: int = 0,
        sigma_delta: str = DEFAULT_MODEL,
        network: NetxNetwork | None = None,
        name: str | None = None,
    ) -> None:
        net = load_network(net_config, first_layer=int(skip_layers)) if network is None else network
        hidden = sum(layer.neuron == SIGMA_DELTA for layer in net.layers)
        if hidden > MAX_HIDDEN_LAYERS:
            raise NetxError(
                f"{net_config}: {hidden} SigmaDelta layers; the Sdnn process holds at most {MAX_HIDDEN_LAYERS}"
            )
        super().__init__(
            net_config=str(net_config),
            skip_layers=int(skip_layers),
            sigma_delta=check_model(sigma_delta),
            name=name,
        )
        self.inp = InPort(shape=(net.n_in,))
        self.out = OutPort(shape=(net.n_out,))
        self.layer_names = layer_names(net)
        """The labels of the layers this process holds, in order (``input``, ``dense1``, ..., ``output``)."""
        sizes = {
            f"{field}_{label}": layer.n_out
            for label, layer in zip(self.layer_names, net.layers, strict=True)
            for field in STATE_FIELDS[layer.neuron]
        }
        for var in state_var_names():
            setattr(self, var, Var(shape=(sizes.get(var, 0),), init=0))
        for var in COUNT_VARS:
            setattr(self, var, Var(shape=(len(self.layer_names),), init=0))

    def state_vars(self, label: str) -> dict[str, Var]:
        """The state Vars of layer ``label`` (one of ``layer_names``), by field (``sigma``, ``act``, ``residue``)."""
        if label not in self.layer_names:
            raise NetxError(f"no layer {label!r} in this Sdnn; it holds {', '.join(self.layer_names)}")
        return {
            field: var
            for field in ("sigma", "act", "residue")
            if (var := getattr(self, f"{field}_{label}", None)) is not None and var.shape != (0,)
        }
