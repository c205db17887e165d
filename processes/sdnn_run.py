"""The SDNN process on its own: integer inputs from a ring buffer through ``Sdnn`` into a ring buffer, on the CPU.

``neuroflyer verify`` runs it with each of the process's models against netx's own network
(``neuroflyer.netx.lava_run``) and a peer's ground truth; the closed loop (``neuroflyer.processes.closed_loop``)
wires the same process between the quantize and dequantize processes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.netx.run_config import DEFAULT_SDNN_MODEL
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL


def run_sdnn(
    path: str | Path,
    x_int: np.ndarray,
    skip_layers: int = 0,
    sigma_delta: str = DEFAULT_MODEL,
    sdnn_model: str = DEFAULT_SDNN_MODEL,
) -> np.ndarray:
    """Feed ``x_int`` (T, n_in), one row per Lava step, into ``Sdnn(path, skip_layers)`` and return every step's
    output, (T, n_out) int32.

    Args:
        path: the netx file (``NetxError`` before Lava starts if the layers from ``skip_layers`` on are unusable).
        x_int: integers: with ``skip_layers=0`` and an Input block its ``a_in`` (x * 2**6), else the first
            Dense's graded spikes.
        skip_layers: as ``Sdnn``'s (netx's ``skip_layers``).
        sigma_delta: the SigmaDelta model (``neuroflyer.netx.sigma_delta``).
        sdnn_model: ``one-process`` or ``netx`` (``neuroflyer.netx.run_config.SDNN_MODELS``).

    Raises:
        NetxError: an unusable file, an input of another width than the network's, or non-integers.
        LavaRunError: Lava failed; the runtime is stopped and no model process is left behind.
    """
    from lava.proc.io import sink, source

    from neuroflyer.lava_runtime import run_graph
    from neuroflyer.netx.errors import NetxError
    from neuroflyer.netx.run_config import sim_config
    from neuroflyer.processes.sdnn.process import Sdnn

    net = Sdnn(net_config=path, skip_layers=skip_layers, sigma_delta=sigma_delta)
    x_int = np.asarray(x_int)
    if x_int.ndim != 2 or x_int.shape[1:] != tuple(net.inp.shape):
        raise NetxError(
            f"input of shape {x_int.shape}; the SDNN from layer {skip_layers} takes (T, {net.inp.shape[0]})"
        )
    if not np.array_equal(x_int, np.rint(x_int)):
        raise NetxError("the input holds non-integers; the fixed-point network takes integers")
    steps = len(x_int)
    src = source.RingBuffer(data=x_int.T.astype(np.int32))
    out = sink.RingBuffer(shape=net.out.shape, buffer=steps)
    src.s_out.connect(net.inp)
    net.out.connect(out.a_in)
    rings = {source.RingBuffer: source.PySendModelFixed, sink.RingBuffer: sink.PyReceiveModelFixed}
    outputs, _ = run_graph(net, sim_config(sigma_delta, rings, sdnn_model), steps, out.data.get)
    return np.asarray(outputs).astype(np.int32).T
