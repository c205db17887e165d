"""lava-dl 0.6.0's netx, imported quietly, and the parts of a ``netx.hdf5.Network`` it gives no public access to.

- ``delta_input``: netx leaves the Input block's own ``inp`` port unconnected ("the input must be handled
  through neuron's bias"), so an observation reaches the in-graph Delta encoder only through the block's
  neuron, ``net.in_layer.neuron.a_in``. With ``skip_layers=1`` (host Delta, as on the chip) ``net.inp`` works.
- ``leaf_processes``: netx's block models register no sub-processes; a top-level ``Network`` works because the
  compiler's traversal of the connections finds its Dense and neuron processes before any model is chosen.
  A ``Network`` built inside a ``SubProcessModel`` (``neuroflyer.processes.sdnn``) is not traversed, so that
  model registers the blocks' own processes (``neuron``, ``synapse``, ... of each of ``net.layers``) itself.
- ``block_neurons``: each block's neuron process (the Vars a sub-process model aliases).
- ``close``: ``Network`` never closes the HDF5 file it reads; left open, the file cannot be rewritten in-process.
- ``import_netx``: importing lava-dl prints two lines that mean nothing to a user of this project (torch's
  "No CUDA runtime is found" and slayer's missing Prophesee toolbox). Only those are dropped; anything else
  printed during the import still reaches the terminal.
"""

from __future__ import annotations

import contextlib
import io
import sys

from neuroflyer.compat import require_version

WRITTEN_FOR = "0.6.0"

QUIET_PREFIXES = (
    "No CUDA runtime is found",
    "WARNING: Prophesee Dataset Toolbox could not be found!",
    "Only Prophesee DVS demo will not run properly.",
    "Please install it from https://github.com/prophesee-ai/prophesee-automotive-dataset-toolbox",
)
"""Lines printed while lava-dl imports that say nothing about this project's runs."""


def import_netx():
    """``lava.lib.dl.netx``, checked to be lava-dl 0.6.0, without its two meaningless start-up lines."""
    if "lava.lib.dl.netx" in sys.modules:
        return sys.modules["lava.lib.dl.netx"]
    require_version("lava-dl", WRITTEN_FOR, "neuroflyer's netx shim")
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            from lava.lib.dl import netx
    finally:
        for captured, stream in ((out, sys.stdout), (err, sys.stderr)):
            kept = [line for line in captured.getvalue().splitlines() if not _quiet(line)]
            if kept:
                print("\n".join(kept), file=stream)
    return netx


def import_slayer():
    """``lava.lib.dl.slayer`` (netx imports it, so it comes quietly and version-checked with ``import_netx``)."""
    import_netx()
    from lava.lib.dl import slayer

    return slayer


def _quiet(line: str) -> bool:
    return line.strip().startswith(QUIET_PREFIXES)


def delta_input(net):
    """The port an in-graph Delta (Input block) network takes its ``x * 2**6`` integers on."""
    return net.in_layer.neuron.a_in


def leaf_processes(net) -> dict:
    """``{name: process}``: the processes netx's blocks hold (their neuron and synapses), block by block."""
    from lava.magma.core.process.process import AbstractProcess

    found = {}
    for i, block in enumerate(net.layers):
        for name, value in vars(block).items():
            if isinstance(value, AbstractProcess) and value is not net:  # ``process``: the block's parent
                found[f"block{i}_{name}"] = value
    return found


def block_neurons(net) -> list:
    """Each block's neuron process (``Delta``, ``SigmaDelta`` or ``Sigma``, holding ``sigma``, ``act`` and
    ``residue`` Vars), in the order of ``net.layers``."""
    return [block.neuron for block in net.layers]


def close(net) -> None:
    """Close the HDF5 file ``netx.hdf5.Network`` opened (it never does so itself)."""
    net.net_config.f.close()
