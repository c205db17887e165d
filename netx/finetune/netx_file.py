"""Reading a converted actor's netx file into ``ChipParams``, writing ``ChipParams`` back as one, and the
network and metadata netx builds from them without a file (what the emulator flies while fine-tuning).

The file is written through lava-dl's own blocks (``netx.blocks.build_blocks`` and ``export_blocks``), so a
fine-tuned network is the same kind of file ``neuroflyer export`` writes and every backend flies. Any depth:
Input -> one Dense per hidden layer -> Output.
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
from neuroflyer.netx.network import SIGMA_DELTA, NetxNetwork, sdnn_from_arrays
from neuroflyer.netx.sigma_delta import CHIP


def read_params(path: str | Path) -> tuple[ChipParams, SdnnMetadata]:
    """The file's integers in float units (/64) and its metadata; refuses files ``export`` did not write."""
    meta = read_metadata(path)
    if meta is None:
        raise NetxError(f"{path}: no neuroflyer metadata (not written by `neuroflyer export`)")
    with open_netx(path) as h5:
        group = h5["layer"]
        layers = [group[str(i)] for i in range(len(group))]
        if len(layers) < 3 or "neuron" not in layers[0]:
            raise NetxError(f"{path}: expected Input -> Dense ... -> Output, got {len(layers)} layers")
        weights = [np.asarray(g["weight"][()], dtype=np.float64) / fp.WEIGHT_SCALE for g in layers[1:]]
        biases = [np.asarray(g["bias"][()], dtype=np.float64) / fp.WEIGHT_SCALE for g in layers[1:-1]]
        vth = [int(g["neuron/vThMant"][()]) for g in layers[1:-1]]
        vth_in = int(layers[0]["neuron/vThMant"][()])
    params = ChipParams(
        weights=weights,
        biases=biases,
        vth_mant=vth,
        input_vth_mant=vth_in,
        codec=meta.codec,
    )
    return params, meta


def layer_contents(path: str | Path) -> dict[str, tuple]:
    """Every dataset (``(dtype, shape, bytes)``) and attribute (its bytes, as ``"name@key"``, keys sorted) under
    the file's ``layer/`` group, in HDF5's name order: the network alone, without the metadata (its report and
    provenance) that a rewrite changes."""
    out: dict[str, tuple] = {}
    with open_netx(path) as h5:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                data = np.asarray(obj[()])
                out[name] = (data.dtype.str, data.shape, data.tobytes())
            for key in sorted(obj.attrs):
                out[f"{name}@{key}"] = (np.asarray(obj.attrs[key]).tobytes(),)

        h5["layer"].visititems(visit)
    return out


def layers_sha256(path: str | Path) -> str:
    """sha256 of ``layer_contents``, in its order."""
    import hashlib

    digest = hashlib.sha256()
    for name, value in layer_contents(path).items():
        if len(value) == 1:  # an attribute
            digest.update(name.encode() + value[0])
        else:
            dtype, shape, data = value
            digest.update(f"{name}:{dtype}:{shape}".encode() + data)
    return digest.hexdigest()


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
        written = [int(h5[f"layer/{i}/neuron/vThMant"][()]) for i in range(1, len(params.weights))]
    if written != list(params.vth_mant):
        raise NetxError(f"{path}: wrote vThMant {written}, meant {params.vth_mant}")
    return meta


def network_of(params: ChipParams) -> NetxNetwork:
    """The network netx builds from a file holding ``params`` (without writing one)."""
    ints = [np.rint(np.asarray(a) * fp.WEIGHT_SCALE).astype(int) for a in (*params.weights, *params.biases)]
    n = len(params.weights)
    net = sdnn_from_arrays(ints[:n], ints[n:], params.vth_mant[0], params.input_vth_mant)
    hidden = [layer for layer in net.layers if layer.neuron == SIGMA_DELTA]
    for layer, mant in zip(hidden, params.vth_mant, strict=True):
        layer.vth, layer.vth_mant = int(mant) << (fp.SPIKE_EXP + fp.STATE_EXP), int(mant)
    return net


def metadata_of(params: ChipParams) -> SdnnMetadata:
    """The network sizes and thresholds of ``params`` with its host codec (what ``Emulator.act`` needs)."""
    return SdnnMetadata(
        obs_dim=params.weights[0].shape[1],
        action_dim=params.weights[-1].shape[0],
        layer_scales=tuple(1.0 for _ in params.biases),  # informational only; the file's own are kept
        threshold=params.vth_mant[0] / fp.WEIGHT_SCALE,
        input_threshold=params.input_vth_mant / fp.WEIGHT_SCALE,
        codec=params.codec,
        hidden_thresholds=tuple(m / fp.WEIGHT_SCALE for m in params.vth_mant),
    )


def chip_controller(params: ChipParams, batch: int, sigma_delta: str = CHIP, track_peaks: bool = False):
    """``params`` flown by the bit-exact emulator through ``Emulator.act`` (ramp, saturation, K), as a file
    holding them flies: an ``EmulatorController`` for ``batch`` robots (``track_peaks``: record the largest
    states and messages)."""
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.emulator_controller import EmulatorController

    emulator = Emulator(network_of(params), batch, sigma_delta, metadata_of(params), track_peaks=track_peaks)
    return EmulatorController(emulator)


def float_actor(params: ChipParams):
    """The 8-bit floor of a converted file: its weights and biases exactly as the file holds them (the
    conversion's scales and rounding) in a float ReLU MLP, without thresholds, time steps or the host's
    saturation. ``nn.Sequential`` of (N, obs_dim) -> (N, action_dim)::

        a = head(W_L relu(... relu(W_1 (c s * obs) + b_1) ...) / output_scale + output_bias)   # no clip
    """
    import torch
    from torch import nn

    codec = params.codec
    gain = codec.input_gain * (codec.input_scales if codec.input_scales.size else 1.0)
    weights = [np.array(w, dtype=np.float64) for w in params.weights]
    weights[0] = weights[0] * gain
    weights[-1] = weights[-1] / np.reshape(codec.output_scale, (-1, 1))
    biases = [*params.biases, np.broadcast_to(codec.output_bias, (weights[-1].shape[0],))]
    mods: list[nn.Module] = []
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        lin = nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(torch.as_tensor(w))
            lin.bias.copy_(torch.as_tensor(np.array(b, dtype=np.float64)))
        mods += [lin] if i == len(weights) - 1 else [lin, nn.ReLU()]
    if codec.head == "tanh":
        mods.append(nn.Tanh())
    return nn.Sequential(*mods).eval()
