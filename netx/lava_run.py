"""Run a netx file in Lava on the CPU (``fixed_pt``) with a given integer input sequence.

This is the reference the emulator is checked against, and what ``bench inference`` times. It drives the input
the way the project's Lava graph does: straight into the Input block's Delta neuron (``a_in``, ints x * 2**6),
because netx leaves the Input block's own ``inp`` port unconnected (lava_sdnn.md pitfall 1). A file whose
first layer is a Dense, or one run with ``skip_layers`` (as on the chip), is driven through ``net.inp`` with
graded spikes.

``run_netx`` takes any netx file netx can build (PilotNet's convolutions included) and arrays in lava-dl's own
layout, the neuron shape then time, so a peer's test data goes in as its tests feed it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.network import has_delta_input, load_network
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL


@dataclass
class LavaRun:
    """Outputs of one Lava run."""

    outputs: np.ndarray
    """(T, n_out) int32 output of the final Sigma at each step."""
    seconds_per_step: float
    """Wall time of the run per step (compiling and forking the model processes excluded)."""


@dataclass
class NetxRun:
    """What ``run_netx`` recorded, in lava-dl's layout (neuron shape, then time)."""

    outputs: np.ndarray
    """(*net.out.shape, T) int32 output of the last layer at each step."""
    probe: np.ndarray | None
    """(*block.out.shape, T) messages the probed block sent at each step, if a block was probed."""
    seconds_per_step: float
    """Wall time of the run per step (compiling and forking the model processes excluded)."""


def run_netx(
    path: str | Path,
    data: np.ndarray,
    steps: int,
    sigma_delta: str = DEFAULT_MODEL,
    skip_layers: int = 0,
    probe_block: int | None = None,
    input_message_bits: int = 16,
    backend: str = "lava-cpu",
) -> NetxRun:
    """Feed ``data`` (*net.inp.shape, T_in) into the netx network of ``path`` for ``steps`` steps.

    The input cycles when ``T_in < steps``, as lava's ``RingBuffer`` does. Without ``skip_layers`` a file
    whose layer 0 is an Input block takes ``data`` on its Delta neuron's ``a_in``; otherwise ``net.inp`` takes
    graded spikes.

    Args:
        probe_block: also record the messages block ``net.layers[probe_block]`` sends (e.g. the block that
            feeds the first Dense, to check the emulator on the Dense layers); CPU only.
        backend: ``lava-cpu``, or ``loihi2`` as lava-dl's hardware test runs it (``test_hdf5_nx.py``): the
            input through ``PyToN3ConvAdapter`` (a convolutional input) or ``PyToNxAdapter`` with 16-bit
            messages, the output through ``NxToPyAdapter`` as 24-bit words, sign-extended here.

    Raises:
        NetxError: the file is unusable or ``data`` has another shape than the input (before Lava starts).
        LavaRunError: Lava failed; the runtime is stopped and no model process is left behind.
    """
    in_graph_delta = skip_layers == 0 and has_delta_input(path)  # NetxError for an unusable file
    from lava.proc.io import sink, source

    from neuroflyer.compat import lava_dl
    from neuroflyer.lava_runtime import run_graph
    from neuroflyer.netx.run_config import loihi2_config, require_backend, sim_config

    require_backend(backend)
    on_chip = backend == "loihi2"
    if on_chip and (in_graph_delta or probe_block is not None):
        raise NetxError(
            "on Loihi 2 the host encodes: give --skip-layers 1 and delta-encoded input (no probe of a layer)"
        )

    netx = lava_dl.import_netx()
    try:
        net = netx.hdf5.Network(
            net_config=str(path), skip_layers=skip_layers, input_message_bits=input_message_bits
        )
    except (KeyError, ValueError, NotImplementedError, RuntimeError) as exc:
        raise NetxError(f"{path}: netx cannot build this network: {type(exc).__name__}: {exc}") from exc
    try:
        port = lava_dl.delta_input(net) if in_graph_delta else net.inp
        data = np.asarray(data)
        if data.ndim < 2 or data.shape[:-1] != tuple(port.shape):
            raise NetxError(
                f"input of shape {data.shape}; {path} takes (*{tuple(port.shape)}, T) "
                f"({'the Delta layer' if in_graph_delta else 'the first layer'}'s shape, then time)"
            )
        if not np.array_equal(data, np.rint(data)):
            raise NetxError("the input holds non-integers; the fixed-point network takes integers")
        src = source.RingBuffer(data=data.astype(np.int32))
        out = sink.RingBuffer(shape=net.out.shape, buffer=steps)
        if on_chip:
            from lava.proc.embedded_io import spike

            adapter = spike.PyToN3ConvAdapter if len(port.shape) > 1 else spike.PyToNxAdapter
            to_chip = adapter(shape=port.shape, num_message_bits=16)
            from_chip = spike.NxToPyAdapter(shape=net.out.shape, num_message_bits=24)
            src.s_out.connect(to_chip.inp)
            to_chip.out.connect(port)
            net.out.connect(from_chip.inp)
            from_chip.out.connect(out.a_in)
        else:
            src.s_out.connect(port)
            net.out.connect(out.a_in)
        probe = None
        if probe_block is not None:
            probe = sink.RingBuffer(shape=net.layers[probe_block].out.shape, buffer=steps)
            net.layers[probe_block].out.connect(probe.a_in)
        rings = {source.RingBuffer: source.PySendModelFixed, sink.RingBuffer: sink.PyReceiveModelFixed}
        if on_chip:
            cfg = loihi2_config(steps)[0]
            cfg.exception_proc_model_map.update(rings)  # the host's ring buffers, as on the CPU
        else:
            cfg = sim_config(sigma_delta, rings)

        def read():
            return out.data.get(), None if probe is None else probe.data.get()

        (outputs, probed), timing = run_graph(net, cfg, steps, read)
    finally:
        lava_dl.close(net)
    outputs = np.asarray(outputs).astype(np.int32)
    if on_chip:
        outputs = (outputs << 8) >> 8  # the chip's 24-bit words, sign-extended (lava-dl's hardware test)
    return NetxRun(
        outputs=outputs,
        probe=None if probed is None else np.asarray(probed).astype(np.int32),
        seconds_per_step=timing["run_s"] / steps,
    )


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
    load_network(path, input_message_bits=input_message_bits)  # raises NetxError before Lava starts
    x_int = np.asarray(x_int)
    run = run_netx(path, x_int.T, x_int.shape[0], sigma_delta, input_message_bits=input_message_bits)
    return LavaRun(outputs=run.outputs.T, seconds_per_step=run.seconds_per_step)
