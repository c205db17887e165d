"""A netx SDNN file read the way lava-dl's ``netx.hdf5.Network`` builds it, as plain integer arrays.

The emulator runs on this description. Every integer here is the one Lava's ``fixed_pt`` models end up using:
weights after netx's ``optimize_weight_bits`` and Lava Dense's clip/truncate, thresholds and biases after the
SigmaDelta process's ``<< (spike_exp + state_exp)``. Reading the file (not our metadata) keeps the emulator
usable on any netx SDNN, such as lava-dl's PilotNet.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.attrs import as_int, shown
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import open_netx

DELTA = "delta"
SIGMA_DELTA = "sigma_delta"
SIGMA = "sigma"


@dataclass
class Layer:
    """One netx block: an optional Dense synapse followed by one neuron population."""

    neuron: str
    """``DELTA`` (netx Input block), ``SIGMA_DELTA`` (Dense + ReLU) or ``SIGMA`` (Dense + integrator)."""
    n_in: int
    """Inputs of the block (equal to ``n_out`` for the Input block)."""
    n_out: int
    """Neurons in the block."""
    vth: int = 0
    """Delta threshold in state units (vThMant << 12); unused by SIGMA."""
    bias: np.ndarray | None = None
    """Per-neuron bias in state units (int32), SIGMA_DELTA only."""
    weight: np.ndarray | None = None
    """(n_out, n_in) int32 weights exactly as Lava's Dense model multiplies them; None for the Input block."""
    weight_exp: int = 0
    """Shift applied to the Dense accumulator: left if positive, right (floor) if negative."""
    graded_input: bool = True
    """False when the Dense gets ``num_message_bits = 0`` and Lava treats inputs as binary spikes."""
    vth_mant: int = 0
    """The file's vThMant (threshold * 64), kept for reports."""


@dataclass
class NetxNetwork:
    """The layers of a netx SDNN file in order, plus where the input goes."""

    layers: list[Layer]
    """Blocks as netx creates them (the input-without-neuron and flatten entries produce none)."""
    path: str = ""
    """File the network was read from."""

    @property
    def n_in(self) -> int:
        return self.layers[0].n_in

    @property
    def n_out(self) -> int:
        return self.layers[-1].n_out

    @property
    def input_is_delta(self) -> bool:
        """True when inputs go to a Delta neuron's ``a_in`` (ints x * 2**6), False for a Dense (spikes)."""
        return self.layers[0].neuron == DELTA

    def without_input(self) -> NetxNetwork:
        """The network after its Input (Delta) block, exactly as ``load_network(path, first_layer=1)`` reads it:
        the Dense blocks, the first taking graded messages (what netx builds with ``skip_layers=1``). Shares the
        arrays; read from what is held, not from the file again."""
        if not self.input_is_delta or len(self.layers) < 2:
            raise NetxError(f"{self.path}: layer 0 is not an Input (Delta) block followed by a Dense block")
        first = Layer(**vars(self.layers[1]))
        first.graded_input = True  # load_network's input_message_bits (16) for a first layer that is a Dense
        return NetxNetwork(layers=[first, *self.layers[2:]], path=self.path)

    def with_thresholds(self, vth_mant: int | None = None, input_vth_mant: int | None = None) -> NetxNetwork:
        """A copy with other thresholds (for the report's threshold-0 comparison); weights are shared."""
        shift = fp.SPIKE_EXP + fp.STATE_EXP
        layers = []
        for layer in self.layers:
            new = Layer(**vars(layer))
            mant = input_vth_mant if layer.neuron == DELTA else vth_mant
            if mant is not None and layer.neuron != SIGMA:
                new.vth, new.vth_mant = int(mant) << shift, int(mant)
            layers.append(new)
        return NetxNetwork(layers=layers, path=self.path)


def layer_types(path: str | Path) -> list[str]:
    """The type of each layer of a netx file in order (``input``, ``conv``, ``flatten``, ``dense``, ...)."""
    with open_netx(path) as h5:
        group = _layer_group(h5, path)
        return [_string(_get(group[str(i)], "type", f"{path}: layer {i}")[()]) for i in range(len(group))]


def has_delta_input(path: str | Path) -> bool:
    """Whether the file's layer 0 is an Input block with a (Delta) neuron, which netx builds as a layer."""
    with open_netx(path) as h5:
        group = _layer_group(h5, path)
        if not len(group):
            raise NetxError(f"{path}: no layers")
        first = group["0"]
        return _string(_get(first, "type", f"{path}: layer 0")[()]) == "input" and "neuron" in first


def load_network(
    path: str | Path, input_message_bits: int = 16, first_layer: int = 0, *, h5: h5py.File | None = None
) -> NetxNetwork:
    """Read a netx SDNN file.

    Args:
        path: the ``.net`` file.
        input_message_bits: what ``netx.hdf5.Network`` is given for a first layer that is a Dense (graded
            input unless 0); an Input block overrides it with its own 16 bits, exactly as netx does.
        first_layer: read the file's layers from this index on (a flatten there is skipped): the part of a
            network the emulator models, e.g. the Dense layers after PilotNet's convolutions, fed with the
            messages of the layer before.
        h5: the file already open (``open_netx``), so that one opening reads it all; None: opened here.

    Raises:
        NetxError: missing or non-HDF5 file, no ``layer`` group, a layer the SDNN emulator does not model, a
            Dense without weights, weights beyond slayer's 8 bits or not integers, a bias or threshold beyond
            the 24-bit state.
    """
    with open_netx(path) if h5 is None else nullcontext(h5) as h5:
        group = _layer_group(h5, path)
        layers: list[Layer] = []
        message_bits = input_message_bits
        n_prev: int | None = None
        for i in range(first_layer, len(group)):
            cfg = group[str(i)]
            kind = _string(_get(cfg, "type", f"{path}: layer {i}")[()])
            where = f"{path}: layer {i} ({kind})"
            if kind == "input":
                n = _size(_get(cfg, "shape", where)[()], where)
                n_prev = n
                if "neuron" in cfg:
                    neuron = _neuron(cfg["neuron"], where)
                    if "weight" in cfg or "bias" in cfg:
                        # Lava's Input block ignores its transform; refusing keeps the file's meaning clear.
                        raise NetxError(f"{where}: input transforms (weight/bias) are not supported")
                    layers.append(Layer(neuron=DELTA, n_in=n, n_out=n, **_threshold(neuron)))
                    message_bits = neuron["message_bits"]
            elif kind == "flatten":
                continue  # a reshape only; dense layers see the same flat vector
            elif kind == "dense":
                if "delay" in cfg:
                    raise NetxError(f"{where}: synaptic delays are not supported")
                if "neuron" not in cfg:
                    raise NetxError(f"{where}: a dense layer without an SDNN neuron is not supported")
                neuron = _neuron(cfg["neuron"], where)
                w_file = _integers(_get(cfg, "weight", where)[()], f"{where}: weights")
                if w_file.ndim not in (1, 2) or not w_file.size:
                    raise NetxError(f"{where}: weights have shape {w_file.shape}; expected (outputs, inputs)")
                if w_file.size and (w_file.min() < fp.WEIGHT_MIN or w_file.max() > fp.WEIGHT_MAX):
                    # netx and Lava's Dense would clip them, silently changing the network.
                    raise NetxError(
                        f"{where}: weights reach [{w_file.min()}, {w_file.max()}], beyond slayer's 8-bit range "
                        f"[{fp.WEIGHT_MIN}, {fp.WEIGHT_MAX}]; netx would clip them"
                    )
                n_out = _size(_get(cfg, "shape", where)[()], where)
                if w_file.ndim == 1 and w_file.size % n_out == 0:
                    w_file = w_file.reshape(n_out, -1)
                if w_file.shape[0] != n_out or (n_prev is not None and w_file.shape[1] != n_prev):
                    raise NetxError(f"{where}: weight shape {w_file.shape} does not fit {n_prev} -> {n_out}")
                for name, size in (("inFeatures", w_file.shape[1]), ("outFeatures", n_out)):
                    if name in cfg:  # informational in netx, but a file that contradicts itself is damaged
                        as_int(cfg[name][()], where, name, size, size)
                bias = _integers(cfg["bias"][()], f"{where}: biases") if "bias" in cfg else None
                if bias is not None and bias.shape not in ((), (1,), (n_out,)):
                    raise NetxError(f"{where}: biases have shape {bias.shape}; expected ({n_out},)")
                if bias is not None and bias.size and np.abs(bias).max() > fp.SHIFTED_INT_MAX:
                    raise NetxError(
                        f"{where}: a bias of {np.abs(bias).max()} (x64 units) does not fit the 24-bit state "
                        f"once shifted by {fp.STATE_SHIFT} (largest {fp.SHIFTED_INT_MAX})"
                    )
                layer = dense_layer(w_file, bias, neuron, graded_input=message_bits > 0)
                layers.append(layer)
                message_bits = neuron["message_bits"]
                n_prev = n_out
            else:
                raise NetxError(f"{where}: layer type {kind!r} is not supported by the SDNN emulator")
    if not layers:
        raise NetxError(f"{path}: no layers")
    if layers[-1].neuron != SIGMA:
        # The project reads integer states from a Sigma; a spiking last layer would need a decoder.
        raise NetxError(f"{path}: the last layer is not a Sigma (sigma_output) layer")
    return NetxNetwork(layers=layers, path=str(path))


def dense_layer(
    w_file: np.ndarray, bias: np.ndarray | None, neuron: dict, graded_input: bool = True
) -> Layer:
    """A Dense block as netx builds it from file integers (weights and bias in x64 units, already int)."""
    weight, weight_exp = lava_dense_weights(w_file)
    n_out = w_file.shape[0]
    layer = Layer(
        neuron=SIGMA if neuron["sigma_output"] else SIGMA_DELTA,
        n_in=w_file.shape[1],
        n_out=n_out,
        weight=weight,
        weight_exp=weight_exp,
        graded_input=graded_input,
    )
    if not neuron["sigma_output"]:
        vars(layer).update(_threshold(neuron))
        bias = np.zeros(n_out, dtype=int) if bias is None else bias
        shift = fp.SPIKE_EXP + fp.STATE_EXP
        layer.bias = np.broadcast_to(bias.astype(np.int32), (n_out,)).copy() << np.int32(shift)
    return layer


def sdnn_from_arrays(
    weights: list[np.ndarray], biases: list[np.ndarray], vth_mant: int, input_vth_mant: int
) -> NetxNetwork:
    """The network netx would build from a file holding these integer weights and biases (x64 units).

    Layout as ``neuroflyer export`` writes it: Input Delta, SigmaDelta layers, Sigma output. Used to try
    conversions without writing files.
    """
    n_in = weights[0].shape[1]
    layers = [Layer(neuron=DELTA, n_in=n_in, n_out=n_in, **_threshold({"vth_mant": int(input_vth_mant)}))]
    for i, w in enumerate(weights):
        last = i == len(weights) - 1
        neuron = {"vth_mant": int(vth_mant), "sigma_output": last, "message_bits": fp.MESSAGE_BITS}
        layers.append(
            dense_layer(
                np.asarray(w).astype(int), None if last else np.asarray(biases[i]).astype(int), neuron
            )
        )
    return NetxNetwork(layers=layers, path="<in memory>")


def require_shape(net: NetxNetwork, n_in: int, n_out: int) -> None:
    """Raise ``NetxError`` unless the network maps ``n_in`` inputs to ``n_out`` outputs."""
    if (net.n_in, net.n_out) != (n_in, n_out):
        raise NetxError(
            f"{net.path}: network has {net.n_in} inputs and {net.n_out} outputs; expected {n_in} -> {n_out}"
        )


def netx_optimize_weight_bits(weight: np.ndarray) -> tuple[np.ndarray, int, int]:
    """lava-dl 0.6.0 ``netx.utils.optimize_weight_bits``, restated so the emulator does not import netx.

    Returns ``(weights, num_weight_bits, weight_exponent)``; a test checks it against the original. The
    arithmetic is kept line for line (including the clip to [-256, 254] of mixed-sign matrices) because Lava
    uses its output.
    """
    max_w, min_w = np.max(weight), np.min(weight)
    if (max_w > 254 and min_w < 0) or (min_w < -256 and max_w > 0):
        weight = np.clip(weight, -256, 254)
        max_w, min_w = np.max(weight), np.min(weight)
    if max_w < 0:
        scale, is_signed = -256 / min_w, 0
    elif min_w >= 0:
        scale, is_signed = 255 / max_w, 0
    else:
        scale, is_signed = np.min([127 / max_w, -128 / min_w]), 1
    scale_bits = np.floor(np.log2(scale)) + is_signed
    n = 8
    while n > 0 and np.sum(np.abs(weight / (2**n) - np.round(weight / (2**n)))) != 0:
        n -= 1
    n -= is_signed
    num_weight_bits = 8 - scale_bits - n
    weight = np.left_shift(weight.astype(np.int32), int(scale_bits))
    return weight.astype(int), int(num_weight_bits), int(-scale_bits)


def lava_dense_weights(w_file: np.ndarray) -> tuple[np.ndarray, int]:
    """The int32 weight matrix and accumulator shift Lava's ``PyDenseModelBitAcc`` uses for file weights."""
    # Imported here: lava.utils is light, but the emulator should not pay for it unless it reads a file.
    from lava.utils.weightutils import clip_weights, determine_sign_mode, truncate_weights

    weight, num_weight_bits, weight_exp = netx_optimize_weight_bits(w_file)
    weight = weight.astype(np.int32)  # the Dense Var is int32
    # netx does not pass its sign mode to the synapse: the Dense model re-derives it from the shifted weights.
    sign_mode = determine_sign_mode(weight)
    weight = clip_weights(weight, sign_mode, num_bits=8)
    weight = truncate_weights(weight, sign_mode, num_weight_bits)
    return np.ascontiguousarray(weight, dtype=np.int32), weight_exp


def _layer_group(h5, path):
    if "layer" not in h5:
        raise NetxError(f"{path} is HDF5 but not a netx network (no 'layer' group)")
    group = h5["layer"]
    if not isinstance(group, h5py.Group):
        raise NetxError(f"{path}: 'layer' is not a group of layers")
    for i in range(len(group)):
        if str(i) not in group:
            raise NetxError(f"{path}: layers are not numbered 0..{len(group) - 1} (no layer/{i})")
        if not isinstance(group[str(i)], h5py.Group):
            raise NetxError(f"{path}: layer/{i} is not a group of layer parameters")
    return group


def _get(cfg, name: str, where: str):
    if name not in cfg:
        raise NetxError(f"{where}: no {name!r} in the file")
    return cfg[name]


def _integers(values, what: str) -> np.ndarray:
    values = np.asarray(values)
    if values.dtype == bool or not np.issubdtype(values.dtype, np.number) or np.iscomplexobj(values):
        raise NetxError(f"{what} are not numbers (dtype {values.dtype})")
    if not np.isfinite(values).all():
        raise NetxError(f"{what} are not finite numbers")
    if values.size and np.abs(values).max() > 2**62:
        raise NetxError(f"{what} reach {np.abs(values).max():g}, beyond any integer the chip holds")
    ints = values.astype(np.int64)
    if not np.array_equal(ints, values):
        raise NetxError(f"{what} are not integers (netx would truncate them)")
    return ints


def _string(value) -> str:
    if isinstance(value, np.ndarray):
        value = value.reshape(-1)[0] if value.size else ""
    return value.decode("ascii", errors="replace") if isinstance(value, bytes) else str(value)


SIZE_MAX = 1 << 20
"""The most neurons one layer may declare (far above any network the emulator models)."""


def _size(shape, where: str) -> int:
    """The neurons of a layer's ``shape`` (positive integers)."""
    dims = np.atleast_1d(np.asarray(shape))
    if dims.dtype == bool or not np.issubdtype(dims.dtype, np.integer) or dims.ndim != 1 or not dims.size:
        raise NetxError(f"{where}: shape must be positive integers, got {shown(shape)}")
    if (dims < 1).any() or np.prod(dims.astype(float)) > SIZE_MAX:
        raise NetxError(
            f"{where}: shape must be positive integers with at most {SIZE_MAX} neurons, got {shown(shape)}"
        )
    return int(np.prod(dims))


def _neuron(cfg, where: str) -> dict:
    if not isinstance(cfg, h5py.Group):
        raise NetxError(f"{where}: 'neuron' is not a group of neuron parameters")
    kind = _string(_get(cfg, "type", f"{where}: neuron")[()])
    if kind != "SDNN":
        raise NetxError(f"{where}: neuron type {kind!r} is not an SDNN neuron")
    # the threshold must fit the 24-bit state; messages are 1 to 24 bits wide
    vth_mant = as_int(cfg["vThMant"][()], where, "vThMant", 0, fp.VTH_MANT_MAX) if "vThMant" in cfg else 0
    bits = fp.MESSAGE_BITS
    if "messageBits" in cfg:
        bits = as_int(cfg["messageBits"][()], where, "messageBits", 1, fp.STATE_BITS)
    return {"vth_mant": vth_mant, "sigma_output": "sigma_output" in cfg, "message_bits": bits}


def _threshold(neuron: dict) -> dict:
    return {"vth": neuron["vth_mant"] << (fp.SPIKE_EXP + fp.STATE_EXP), "vth_mant": neuron["vth_mant"]}
