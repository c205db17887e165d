"""lava-dl's own sigma-delta blocks holding a rescaled ReLU MLP, and their export as a netx file.

The blocks are ``slayer.block.sigma_delta.Input``, one ``Dense`` per hidden layer and ``Output``, exported with
their ``export_hdf5`` into ``layer/<i>``, so the file is what lava-dl's tools write and netx reads. Hidden biases
go through ``MeanOnlyBatchNorm`` (running_mean = -b), the only bias route slayer exports; the output bias and
the per-action output scale are applied by the host (``netx.host.HostCodec.decode``).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import torch
from torch import nn

from neuroflyer.netx.metadata import SdnnMetadata, write_metadata


def build_blocks(
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    threshold: float | tuple[float, ...],
    input_threshold: float,
) -> nn.ModuleList:
    """slayer blocks Input -> Dense per hidden layer -> Output holding the (already rescaled) float parameters.

    ``threshold`` is one for every hidden layer or one per hidden layer.
    """
    from neuroflyer.compat import lava_dl

    slayer = lava_dl.import_slayer()
    relu = torch.nn.functional.relu
    per_layer = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (len(weights) - 1,))
    base = {"threshold": float(per_layer[0]), "activation": relu}
    blocks = nn.ModuleList(
        [slayer.block.sigma_delta.Input({"threshold": input_threshold, "activation": relu})]
    )
    for w, b, th in zip(weights[:-1], biases, per_layer, strict=False):
        hidden = {"threshold": float(th), "activation": relu, "norm": slayer.neuron.norm.MeanOnlyBatchNorm}
        blk = slayer.block.sigma_delta.Dense(hidden, w.shape[1], w.shape[0])
        blk.synapse.weight.data[:] = torch.as_tensor(w, dtype=torch.float32).reshape(blk.synapse.weight.shape)
        blk.neuron.norm.running_mean = -torch.as_tensor(b, dtype=torch.float32)
        blk.neuron.norm.update = False
        blocks.append(blk)
    out = slayer.block.sigma_delta.Output(base, weights[-1].shape[1], weights[-1].shape[0])
    out.synapse.weight.data[:] = torch.as_tensor(weights[-1], dtype=torch.float32).reshape(
        out.synapse.weight.shape
    )
    blocks.append(out)
    blocks.eval()
    # slayer only learns its blocks' shapes from a forward pass, and export_hdf5 writes those shapes.
    with torch.no_grad():
        x = torch.zeros(1, weights[0].shape[1], 2)
        for blk in blocks:
            x = blk(x)
    return blocks


def export_blocks(blocks: nn.ModuleList, path: str | Path, meta: SdnnMetadata) -> None:
    """Write the blocks as ``layer/<i>`` (lava-dl's layout) and the metadata as ``neuroflyer/``.

    Built in memory and written in one go: a disk that refuses the write then raises an ``OSError`` here,
    where HDF5 writing to the disk itself crashes the process.
    """
    import io

    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as h5:
        layer = h5.create_group("layer")
        for i, blk in enumerate(blocks):
            blk.export_hdf5(layer.create_group(str(i)))
        write_metadata(h5, meta)
    Path(path).write_bytes(buffer.getvalue())
