"""Run a netx file in Lava on the CPU (``fixed_pt``) with a given integer input sequence.

This is the reference the emulator is checked against, and what ``bench inference`` times. It drives the input
the way the project's Lava graph does: straight into the Input block's Delta neuron (``a_in``, ints x * 2**6),
because netx leaves the Input block's own ``inp`` port unconnected (lava_sdnn.md pitfall 1). A file whose
first layer is a Dense is driven through ``net.inp`` with graded spikes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuroflyer.netx.network import load_network
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL


@dataclass
class LavaRun:
    """Outputs of one Lava run."""

    outputs: np.ndarray
    """(T, n_out) int32 output of the final Sigma at each step."""
    seconds_per_step: float
    """Wall time of the run per step (compiling and forking the model processes excluded)."""


def run_in_lava(
    path: str | Path,
    x_int: np.ndarray,
    sigma_delta: str = DEFAULT_MODEL,
    input_message_bits: int = 16,
) -> LavaRun:
    """Feed ``x_int`` (T, n_in) through the file's network in Lava and return every step's output.

    Args:
        path: netx file; checked with ``load_network`` first, so a bad file fails before any Lava process
            starts.
        x_int: integer inputs, one row per Lava step.
        sigma_delta: SigmaDelta model, ``chip`` or ``corrected`` (``neuroflyer.netx.sigma_delta``).
        input_message_bits: passed to ``netx.hdf5.Network`` (matters only when layer 0 is a Dense).

    Raises:
        NetxError: the file is unusable (before Lava starts).
        LavaRunError: Lava failed; the runtime is stopped and no model process is left behind.
    """
    net_desc = load_network(
        path, input_message_bits=input_message_bits
    )  # raises NetxError before Lava starts
    from lava.proc.io import sink, source

    from neuroflyer.compat import lava_dl
    from neuroflyer.lava_runtime import run_graph
    from neuroflyer.netx.run_config import sim_config

    x_int = np.asarray(x_int)
    steps = x_int.shape[0]
    net = lava_dl.import_netx().hdf5.Network(net_config=str(path), input_message_bits=input_message_bits)
    try:
        src = source.RingBuffer(data=x_int.T.astype(np.int32))
        if net_desc.input_is_delta:
            src.s_out.connect(lava_dl.delta_input(net))
        else:
            src.s_out.connect(net.inp)
        out = sink.RingBuffer(shape=net.out.shape, buffer=steps)
        net.out.connect(out.a_in)
        cfg = sim_config(
            sigma_delta,
            {source.RingBuffer: source.PySendModelFixed, sink.RingBuffer: sink.PyReceiveModelFixed},
        )
        data, timing = run_graph(net, cfg, steps, out.data.get)
    finally:
        lava_dl.close(net)
    return LavaRun(outputs=np.asarray(data).T.astype(np.int32), seconds_per_step=timing["run_s"] / steps)
