"""Torch ReLU actor -> slayer sigma-delta blocks -> netx HDF5 file with the project's metadata: the stages of
``netx.recipe.ConversionRecipe`` run in order.

The blocks are lava-dl's own (``slayer.block.sigma_delta.Input``, one ``Dense`` per hidden layer, ``Output``),
exported with their ``export_hdf5`` into ``layer/<i>``, so the file is what lava-dl's tools write and netx
reads. Hidden biases go through ``MeanOnlyBatchNorm`` (running_mean = -b), the only bias route slayer exports;
the output bias and the per-action output scale are applied by the host (``netx.host.HostCodec.decode``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch import nn

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.conversion_report import build_report
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.metadata import SdnnMetadata, write_metadata
from neuroflyer.netx.network import NetxNetwork, load_network
from neuroflyer.netx.neuron_scales import neuron_scales
from neuroflyer.netx.recipe import DEFAULT, ConversionRecipe
from neuroflyer.netx.rescale import Scales, SdnnTarget, apply_scales, choose_scales
from neuroflyer.netx.sigma_delta import CORRECTED

TRIM_CONTROL_STEPS = 50
"""Control steps the network holds obs = 0 before the trim reads its output (it is steady long before); even,
so the host's dither has flipped back to its first sign. Under the dither the neurons near their thresholds
keep sending, and the stock model's truncation of each message moves the output a little with every one, so
there the trim holds at this point of the hold, and fine-tuning learns the output bias over whole episodes."""


def actor_parameters(actor: nn.Module) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Weights and biases of a ReLU MLP's Linear layers as float64 arrays (Linear, ReLU, ..., Linear)."""
    mods = list(actor.children()) if isinstance(actor, nn.Sequential) else []
    kinds = [type(m).__name__ for m in mods] or [type(actor).__name__]
    layout_ok = len(mods) >= 3 and len(mods) % 2 == 1
    layout_ok = layout_ok and all(isinstance(m, nn.Linear) for m in mods[::2])
    if not layout_ok or not all(isinstance(m, nn.ReLU) for m in mods[1::2]):
        raise NetxError(f"the SDNN conversion needs a ReLU MLP, Linear-ReLU-...-Linear; got {kinds}")
    linears = mods[::2]
    for a, b in zip(linears[:-1], linears[1:], strict=True):
        if a.out_features != b.in_features or a.bias is None or b.bias is None:
            raise NetxError(f"actor layers {a} -> {b} do not chain (or lack a bias)")
    weights = [m.weight.detach().double().numpy() for m in linears]
    biases = [m.bias.detach().double().numpy() for m in linears]
    return weights, biases


def threshold_mant(threshold: float, what: str = "threshold") -> int:
    """vThMant slayer exports for a float threshold (floor to 1/64, as ``Neuron.v_th_mant``).

    Raises:
        NetxError: not a number, negative, or too large for the 24-bit state (vThMant << 12 < 2**23).
    """
    if not np.isfinite(threshold) or threshold < 0:
        raise NetxError(f"{what} must be a finite number >= 0, got {threshold}")
    mant = int(threshold * fp.WEIGHT_SCALE)
    if mant > fp.VTH_MANT_MAX:
        raise NetxError(
            f"{what} {threshold:g} needs vThMant {mant}, beyond the {fp.VTH_MANT_MAX} a 24-bit state holds "
            f"(thresholds must be below {(fp.VTH_MANT_MAX + 1) / fp.WEIGHT_SCALE:g})"
        )
    return mant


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


@dataclass
class Converted:
    """What ``convert_actor`` produced."""

    path: Path
    """The netx file written."""
    meta: SdnnMetadata
    """Its metadata (the report is ``meta.report``)."""
    scales: Scales
    """The rescaling factors."""


def convert_actor(
    actor: nn.Module,
    calibration: np.ndarray,
    out_path: str | Path,
    recipe: ConversionRecipe = DEFAULT,
    source_sha256: str = "",
    source_path: str = "",
) -> Converted:
    """Convert ``actor`` by ``recipe`` into the netx file ``out_path``, calibrated on ``calibration``: (n, n_in)
    observations (one sequence) or (episodes, steps, n_in) (``netx.recipe.convert``).

    Raises:
        NetxError: not a ReLU MLP, bad recipe or calibration, weights that would saturate without rescaling,
            or a layer the thresholds silence.
    """
    recipe.check()
    weights, biases = actor_parameters(actor)
    obs, episode_length = _calibrate(calibration, weights[0].shape[1])
    hidden_th = recipe.hidden_thresholds(len(weights) - 1)
    vths = [threshold_mant(t) for t in hidden_th]
    input_threshold = recipe.threshold if recipe.input_threshold is None else recipe.input_threshold
    vth_in = threshold_mant(input_threshold)
    input_gain, calib, host_limit = _saturate(recipe, obs)
    scales = _scale(recipe, weights, biases, calib, input_gain, episode_length, vths[0], vth_in)
    sw, sb = apply_scales(weights, biases, scales)
    if not recipe.rescale:
        for i, arr in enumerate([*sw, *sb]):
            if np.abs(arr).max() > fp.WEIGHT_LIMIT:
                what = f"layer {i + 1} weights" if i < len(sw) else f"layer {i - len(sw) + 1} biases"
                raise NetxError(
                    f"{what} reach {np.abs(arr).max():.3f}, beyond the 8-bit range +-{fp.WEIGHT_LIMIT:.3f}; "
                    "they would saturate. Convert with rescaling enabled."
                )
    n_in = weights[0].shape[1]
    meta = SdnnMetadata(
        obs_dim=n_in,
        action_dim=weights[-1].shape[0],
        layer_scales=tuple(float(np.median(s)) for s in scales.hidden),
        threshold=vths[0] / fp.WEIGHT_SCALE,
        input_threshold=vth_in / fp.WEIGHT_SCALE,
        codec=recipe.host_codec(n_in, scales.input_gain, scales.output, biases[-1].copy(), host_limit, vths),
        hidden_thresholds=tuple(v / fp.WEIGHT_SCALE for v in vths),
        sigma_delta_model=recipe.sigma_delta,
        # Scales searched and trimmed on a SigmaDelta model no chip is known to run (netx.sigma_delta).
        chip_unverified="corrected_sigma_delta" if recipe.sigma_delta == CORRECTED else "",
        source_sha256=source_sha256,
        source_path=str(source_path),
    )
    meta.codec.check(meta.obs_dim, meta.action_dim)
    blocks = build_blocks(sw, sb, tuple(v / fp.WEIGHT_SCALE for v in vths), vth_in / fp.WEIGHT_SCALE)
    out_path = Path(out_path)
    export_blocks(blocks, out_path, meta)
    with torch.no_grad():  # the torch module itself is the reference, not our float64 copy of it
        reference = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
        if recipe.output_trim:
            at_zero = actor(torch.zeros(1, n_in)).double().numpy()[0]
            meta.codec = _trim(load_network(out_path), meta, at_zero, recipe.sigma_delta)
    meta.report = build_report(
        out_path, meta, weights, biases, scales, sw, sb, obs, recipe.sigma_delta, reference
    )
    silent = silent_layers(meta.report)
    if silent:
        out_path.unlink(missing_ok=True)
        raise NetxError(
            f"threshold {meta.threshold:g} (input {meta.input_threshold:g}) silences {', '.join(silent)}: "
            f"no message on the {len(obs)} calibration observations, so the network would never react to them; "
            "lower the threshold"
        )
    with h5py.File(out_path, "r+") as h5:
        write_metadata(h5, meta)
    return Converted(path=out_path, meta=meta, scales=scales)


def _calibrate(calibration: np.ndarray, n_in: int) -> tuple[np.ndarray, int | None]:
    """The calibration observations as one (n, n_in) array, and the episodes' length (None: one sequence)."""
    obs = np.asarray(calibration, dtype=np.float64)
    episode_length = obs.shape[1] if obs.ndim == 3 else None
    if obs.ndim == 3:
        obs = obs.reshape(-1, obs.shape[-1])
    if obs.ndim != 2 or obs.shape[1] != n_in or len(obs) < 2 or not np.isfinite(obs).all():
        raise NetxError(
            f"calibration observations must be a finite (n >= 2, {n_in}) or (episodes, steps, {n_in}) array; "
            f"got {np.shape(calibration)}"
        )
    return obs, episode_length


def _saturate(recipe: ConversionRecipe, obs: np.ndarray) -> tuple[float | None, np.ndarray, float]:
    """The input gain (None: the scale stage calibrates it), the observations as the host will feed them, and
    the host's saturation point (0: none)."""
    input_gain, calib, host_limit = recipe.input_gain, obs, 0.0
    if recipe.obs_limit is not None:
        if input_gain is None:  # the largest gain whose own saturation point is the limit
            input_gain = fp.INPUT_INT_LIMIT / (fp.WEIGHT_SCALE * recipe.obs_limit)
        host_limit = min(recipe.obs_limit, fp.saturation_point(input_gain))
        calib = np.clip(obs, -host_limit, host_limit)  # what the quantizer feeds
    return input_gain, calib, host_limit


def _scale(recipe, weights, biases, calib, input_gain, episode_length, vth_mant, input_vth_mant) -> Scales:
    """The rescaling factors within the recipe's limits on ``calib``."""
    limits = recipe.limits()
    if recipe.rescale and recipe.neuron_scales:
        if input_gain is None:
            input_gain = min(limits.max_input_gain, limits.state_target / np.abs(calib).max())
        return neuron_scales(
            weights,
            biases,
            calib,
            input_gain,
            limits.state_target,
            limits.message_target,
            limits.weight,
            episode_length=episode_length,
            startup_steps=max(int(recipe.ramp_steps), 1),
            margin=recipe.neuron_margin,
        )
    if recipe.rescale:
        target = SdnnTarget(vth_mant, input_vth_mant, recipe.steps_per_control, recipe.sigma_delta)
        return choose_scales(weights, biases, calib, limits, input_gain, recipe.search_scales, target)
    gain = 1.0 if recipe.input_gain is None else float(recipe.input_gain)
    return Scales(gain, (1.0,) * (len(weights) - 1), np.ones(weights[-1].shape[0]))


def _trim(net: NetxNetwork, meta: SdnnMetadata, ann_at_zero: np.ndarray, sigma_delta: str) -> HostCodec:
    """The trim stage: the codec with the output bias that makes the SDNN's unclipped action at obs = 0 equal
    ``ann_at_zero`` (``models.trim.bias_for``), its output read at the last Lava step of a control step after
    ``TRIM_CONTROL_STEPS``, averaged over the two signs of the dither (equal without one)."""
    from neuroflyer.models.trim import bias_for
    from neuroflyer.netx.emulator import Emulator

    emu = Emulator(net, batch=1, sigma_delta=sigma_delta, meta=meta, counting=False)
    zero = np.zeros((1, meta.obs_dim))
    for _ in range(TRIM_CONTROL_STEPS):
        emu.act(zero)
    y = [fp.output_to_float(emu.control_output(zero))[0] for _ in range(2)]
    return meta.codec.replace(output_bias=bias_for(ann_at_zero, np.mean(y, axis=0), meta.codec.output_scale))


def silent_layers(report: dict) -> list[str]:
    """Spiking layers that sent no message at all on the calibration data (``build_report``'s dict)."""
    return [e["name"] for e in report["layers"] if e["name"] != "output" and e["messages_per_inference"] == 0]
