"""The SDNN of a netx file as one Lava process: integers in, the final Sigma's integers out."""

from __future__ import annotations

from pathlib import Path

from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess

from neuroflyer.netx.network import NetxNetwork, load_network
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, check_model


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

    Contract: ``inp`` has the shape of the first block's input, ``out`` that of the last block's output, both
    int32 vectors; the output at step t is the network's answer to the inputs of steps 1..t, exactly as
    netx's own blocks compute it. Its models (``models.py``): ``PySdnnModel``, the whole network in one OS
    process (the emulator; ``fixed_pt``, chosen by ``Loihi2SimCfg`` unless ``select_sub_proc_model``), and
    ``SdnnNetxModel``, the expansion into ``netx.hdf5.Network(net_config, skip_layers)``, chosen where
    ``select_sub_proc_model`` is set (``neuroflyer.netx.run_config``: ``--sdnn-model netx`` and Loihi 2).

    Parameters
    ----------
    net_config : str or Path
        The netx file; read here (``neuroflyer.netx.network.load_network``: ``NetxError`` if unusable).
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
        super().__init__(
            net_config=str(net_config),
            skip_layers=int(skip_layers),
            sigma_delta=check_model(sigma_delta),
            name=name,
        )
        self.inp = InPort(shape=(net.n_in,))
        self.out = OutPort(shape=(net.n_out,))
