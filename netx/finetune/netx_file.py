"""Reading a converted actor's netx file into ``ChipParams`` and writing ``ChipParams`` back as one.

The file is written through lava-dl's own blocks (``netx.blocks.build_blocks`` and ``export_blocks``), so a
fine-tuned network is the same kind of file ``neuroflyer export`` writes and every backend flies.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.finetune.chip_model import ChipParams
from neuroflyer.netx.metadata import SdnnMetadata, open_netx, read_metadata


def read_params(path: str | Path) -> tuple[ChipParams, SdnnMetadata]:
    """The file's integers in float units (/64) and its metadata; refuses files ``export`` did not write."""
    meta = read_metadata(path)
    if meta is None:
        raise NetxError(f"{path}: no neuroflyer metadata (not written by `neuroflyer export`)")
    with open_netx(path) as h5:
        group = h5["layer"]
        layers = [group[str(i)] for i in range(len(group))]
        if len(layers) != 4 or "neuron" not in layers[0]:
            raise NetxError(f"{path}: expected Input -> Dense -> Dense -> Output, got {len(layers)} layers")
        weights = [np.asarray(g["weight"][()], dtype=np.float64) / fp.WEIGHT_SCALE for g in layers[1:]]
        biases = [np.asarray(g["bias"][()], dtype=np.float64) / fp.WEIGHT_SCALE for g in layers[1:3]]
        vth = [int(g["neuron/vThMant"][()]) for g in layers[1:3]]
        vth_in = int(layers[0]["neuron/vThMant"][()])
    params = ChipParams(
        weights=weights,
        biases=biases,
        vth_mant=vth,
        input_vth_mant=vth_in,
        codec=meta.codec,
    )
    return params, meta


def write_params(params: ChipParams, meta: SdnnMetadata, path: str | Path, **changes) -> SdnnMetadata:
    """Write ``params`` as a netx file with ``meta`` updated to them (thresholds, host codec) and to
    ``changes`` (other metadata fields, e.g. the report)."""
    from neuroflyer.netx.blocks import build_blocks, export_blocks

    # slayer exports vThMant = int(threshold * 64); mant / 64 is a dyadic number, so that is exact.
    blocks = build_blocks(
        params.weights,
        params.biases,
        tuple(m / fp.WEIGHT_SCALE for m in params.vth_mant),
        params.input_vth_mant / fp.WEIGHT_SCALE,
    )
    meta = dataclasses.replace(
        meta,
        threshold=params.vth_mant[0] / fp.WEIGHT_SCALE,
        hidden_thresholds=tuple(m / fp.WEIGHT_SCALE for m in params.vth_mant),
        input_threshold=params.input_vth_mant / fp.WEIGHT_SCALE,
        codec=params.codec,
        **changes,
    )
    export_blocks(blocks, path, meta)
    with h5py.File(path, "r") as h5:
        written = [int(h5[f"layer/{i}/neuron/vThMant"][()]) for i in (1, 2)]
    if written != list(params.vth_mant):
        raise NetxError(f"{path}: wrote vThMant {written}, meant {params.vth_mant}")
    return meta
