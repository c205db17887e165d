"""Torch ReLU actor -> slayer sigma-delta blocks -> netx HDF5 file with the project's metadata.

The blocks are lava-dl's own (``slayer.block.sigma_delta.Input``, two ``Dense``, ``Output``), exported with
their ``export_hdf5`` into ``layer/<i>``, so the file is what lava-dl's tools write and netx reads. Hidden
biases go through ``MeanOnlyBatchNorm`` (running_mean = -b), the only bias route slayer exports; the output
bias and the per-action output scale are applied by the host (``fixed_point.dequantize_action``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch import nn

from neuroflyer.envs import ACTION_DIM, OBS_DIM, EnvConfig
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.dither import default_dither
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import SdnnMetadata, write_metadata
from neuroflyer.netx.network import load_network
from neuroflyer.netx.neuron_scales import neuron_scales
from neuroflyer.netx.output_trim import with_trim
from neuroflyer.netx.report import build_report
from neuroflyer.netx.rescale import ScaleLimits, Scales, SdnnTarget, apply_scales, choose_scales
from neuroflyer.netx.sigma_delta import CORRECTED, DEFAULT_MODEL, check_model


@dataclass
class ConversionConfig:
    """Options of the ANN -> SDNN conversion."""

    threshold: float = 0.1
    """Delta threshold of the hidden layers in activation units (slayer floors it to 1/64: 0.1 -> 6/64)."""
    input_threshold: float | None = None
    """Threshold of the input Delta layer in units of input_gain * obs; None means ``threshold``."""
    steps_per_control: int = 4
    """Lava steps the SDNN gets per control step with the observation held (>= 3 Dense delays + 1)."""
    input_gain: float | None = None
    """Fixed input gain c; None chooses it by calibration (capped at ``limits.max_input_gain``)."""
    rescale: bool = True
    """Rescale layers by ReLU homogeneity; without it weights beyond the 8-bit range are an error."""
    search_scales: bool = True
    """Pick the scales with the smallest quantized error within the limits (else the largest allowed)."""
    limits: ScaleLimits | None = None
    """Bounds for the rescaling (defaults: ``ScaleLimits()``)."""
    sigma_delta: str = DEFAULT_MODEL
    """SigmaDelta model the scale search emulates and the report is measured with (``netx.sigma_delta``)."""
    layer_thresholds: tuple[float, ...] | None = None
    """Threshold of each hidden layer; None gives every hidden layer ``threshold``."""
    ramp_steps: int = 0
    """Start-up ramp length in Lava steps (``netx.startup_ramp``); 0: none."""
    preroll: bool = False
    """Feed the ramp before the episode's first control step (``netx.startup_ramp``), not inside it."""
    output_trim: bool = False
    """Set the host's output bias so the SDNN's steady action at obs = 0 is the ANN's (``netx.output_trim``)."""
    obs_limit: float | None = None
    """The host saturates |obs| here before the input gain, and the scales are calibrated on what the quantizer
    then feeds. Without ``input_gain`` the gain becomes the one whose own 12-bit saturation point this is;
    with it, a smaller gain keeps the input messages small while the limit still bounds the hidden states.
    None: the gain is calibrated on the raw observations."""
    neuron_scales: bool = False
    """One scale per hidden neuron, each as large as its own limits allow (``netx.neuron_scales``)."""
    dither: float | None = 0.0
    """Amplitude of the host's dither (``netx.dither``), in scaled observation units; 0: none; None:
    ``netx.dither.default_dither`` of the hidden thresholds' mantissas."""

    def hidden_thresholds(self, n_hidden: int = 2) -> tuple[float, ...]:
        """The threshold of each hidden layer."""
        if self.layer_thresholds is None:
            return (self.threshold,) * n_hidden
        return tuple(float(t) for t in self.layer_thresholds)

    def check(self) -> None:
        """Raise ``NetxError`` for an option no conversion can use (before any work starts)."""
        threshold_mant(self.threshold, "threshold")
        if self.layer_thresholds is not None:
            if len(self.layer_thresholds) != 2:
                raise NetxError(
                    f"layer thresholds need one per hidden layer (2), got {self.layer_thresholds}"
                )
            for t in self.layer_thresholds:
                threshold_mant(t, "layer threshold")
        if (
            isinstance(self.ramp_steps, bool)
            or int(self.ramp_steps) != self.ramp_steps
            or self.ramp_steps < 0
        ):
            raise NetxError(f"ramp steps must be an integer >= 0, got {self.ramp_steps}")
        if self.dither is not None and not (np.isfinite(self.dither) and self.dither >= 0):
            raise NetxError(f"dither must be a number >= 0, got {self.dither}")
        if self.obs_limit is not None and not (np.isfinite(self.obs_limit) and self.obs_limit > 0):
            raise NetxError(f"observation limit must be a positive number, got {self.obs_limit}")
        if self.input_threshold is not None:
            threshold_mant(self.input_threshold, "input threshold")
        if isinstance(self.steps_per_control, bool) or int(self.steps_per_control) != self.steps_per_control:
            raise NetxError(f"steps_per_control must be an integer, got {self.steps_per_control}")
        if self.steps_per_control < 1:
            raise NetxError(f"steps_per_control must be >= 1, got {self.steps_per_control}")
        if self.input_gain is not None and not (np.isfinite(self.input_gain) and self.input_gain > 0):
            raise NetxError(f"input gain must be a positive number, got {self.input_gain}")
        check_model(self.sigma_delta)
        limits = self.limits or ScaleLimits()
        if not (np.isfinite(limits.state_target) and 0 < limits.state_target <= fp.STATE_LIMIT):
            raise NetxError(f"state target must be in (0, {fp.STATE_LIMIT:g}], got {limits.state_target}")
        if not limits.message_target > 0:  # inf is allowed: it ignores the message width (simulation only)
            raise NetxError(f"message target must be > 0, got {limits.message_target}")


def actor_parameters(actor: nn.Module) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Weights and biases of the actor's Linear layers as float64 arrays, checking it is 12-64-64-6 ReLU."""
    mods = list(actor.children()) if isinstance(actor, nn.Sequential) else []
    linears = [m for m in mods if isinstance(m, nn.Linear)]
    acts = [m for m in mods if not isinstance(m, nn.Linear)]
    if len(linears) != 3 or len(acts) != 2 or not all(isinstance(m, nn.ReLU) for m in acts):
        kinds = [type(m).__name__ for m in mods] or [type(actor).__name__]
        raise NetxError(f"the SDNN conversion needs Linear-ReLU-Linear-ReLU-Linear; got {kinds}")
    if linears[0].in_features != OBS_DIM or linears[-1].out_features != ACTION_DIM:
        raise NetxError(
            f"actor maps {linears[0].in_features} -> {linears[-1].out_features}; "
            f"expected {OBS_DIM} -> {ACTION_DIM}"
        )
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
    """slayer blocks Input -> Dense -> Dense -> Output holding the (already rescaled) float parameters.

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
    observations: np.ndarray,
    out_path: str | Path,
    config: ConversionConfig | None = None,
    source_sha256: str = "",
    source_path: str = "",
) -> Converted:
    """Convert ``actor`` into a netx SDNN file calibrated on ``observations`` (n, 12) and report on it.

    Raises:
        NetxError: wrong architecture, bad options, or (without rescaling) weights that would saturate.
    """
    cfg = config or ConversionConfig()
    cfg.check()
    weights, biases = actor_parameters(actor)
    obs = np.asarray(observations, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != OBS_DIM or len(obs) < 2 or not np.isfinite(obs).all():
        raise NetxError(
            f"calibration observations must be a finite (n >= 2, {OBS_DIM}) array; got {obs.shape}"
        )
    limits = cfg.limits or ScaleLimits()
    if cfg.ramp_steps:
        limits = dataclasses.replace(limits, startup_messages=False)  # the ramp spreads the first step
    hidden_th = cfg.hidden_thresholds(len(weights) - 1)
    vths = [threshold_mant(t) for t in hidden_th]
    input_gain, calib, host_limit = cfg.input_gain, obs, 0.0
    if cfg.obs_limit is not None:
        if input_gain is None:  # the largest gain whose own saturation point is the limit
            input_gain = fp.INPUT_INT_LIMIT / (fp.WEIGHT_SCALE * cfg.obs_limit)
        host_limit = min(cfg.obs_limit, fp.saturation_point(input_gain))
        calib = np.clip(obs, -host_limit, host_limit)  # what the quantizer feeds
    if cfg.rescale and cfg.neuron_scales:
        if input_gain is None:
            input_gain = min(limits.max_input_gain, limits.state_target / np.abs(calib).max())
        episode = EnvConfig().episode_length
        scales = neuron_scales(
            weights,
            biases,
            calib,
            input_gain,
            limits.state_target,
            limits.message_target,
            limits.weight,
            episode_length=episode if len(calib) % episode == 0 else None,
            startup_steps=max(int(cfg.ramp_steps), 1),
        )
    elif cfg.rescale:
        input_threshold = cfg.threshold if cfg.input_threshold is None else cfg.input_threshold
        target = SdnnTarget(
            vths[0],
            threshold_mant(input_threshold),
            cfg.steps_per_control,
            cfg.sigma_delta,
        )
        scales = choose_scales(weights, biases, calib, limits, input_gain, cfg.search_scales, target)
    else:
        gain = 1.0 if cfg.input_gain is None else float(cfg.input_gain)
        scales = Scales(gain, (1.0,) * (len(weights) - 1), np.ones(weights[-1].shape[0]))
    sw, sb = apply_scales(weights, biases, scales)
    if not cfg.rescale:
        for i, arr in enumerate([*sw, *sb]):
            if np.abs(arr).max() > fp.WEIGHT_LIMIT:
                what = f"layer {i + 1} weights" if i < len(sw) else f"layer {i - len(sw) + 1} biases"
                raise NetxError(
                    f"{what} reach {np.abs(arr).max():.3f}, beyond the 8-bit range +-{fp.WEIGHT_LIMIT:.3f}; "
                    "they would saturate. Convert with rescaling enabled."
                )
    input_threshold = cfg.threshold if cfg.input_threshold is None else cfg.input_threshold
    vth_in = threshold_mant(input_threshold)
    meta = SdnnMetadata(
        obs_dim=OBS_DIM,
        action_dim=ACTION_DIM,
        input_gain=scales.input_gain,
        output_scale=scales.output,
        output_bias=biases[-1].copy(),
        layer_scales=tuple(float(np.median(s)) for s in scales.hidden),
        threshold=vths[0] / fp.WEIGHT_SCALE,
        input_threshold=vth_in / fp.WEIGHT_SCALE,
        steps_per_control=int(cfg.steps_per_control),
        startup_ramp_steps=int(cfg.ramp_steps),
        startup_preroll=bool(cfg.preroll and cfg.ramp_steps),
        dither=float(default_dither(vths) if cfg.dither is None else cfg.dither),
        hidden_thresholds=tuple(v / fp.WEIGHT_SCALE for v in vths),
        obs_limit=min(host_limit or np.inf, fp.saturation_point(scales.input_gain)),
        sigma_delta_model=cfg.sigma_delta,
        # Scales searched and trimmed on a SigmaDelta model no chip is known to run (netx.sigma_delta).
        chip_unverified="corrected_sigma_delta" if cfg.sigma_delta == CORRECTED else "",
        source_sha256=source_sha256,
        source_path=str(source_path),
    )
    blocks = build_blocks(sw, sb, tuple(v / fp.WEIGHT_SCALE for v in vths), vth_in / fp.WEIGHT_SCALE)
    out_path = Path(out_path)
    export_blocks(blocks, out_path, meta)
    with torch.no_grad():  # the torch module itself is the reference, not our float64 copy of it
        reference = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
        if cfg.output_trim:
            at_zero = actor(torch.zeros(1, OBS_DIM)).double().numpy()[0]
            meta = with_trim(load_network(out_path), meta, at_zero, cfg.sigma_delta)
    meta.report = build_report(
        out_path, meta, weights, biases, scales, sw, sb, obs, cfg.sigma_delta, reference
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


def silent_layers(report: dict) -> list[str]:
    """Spiking layers that sent no message at all on the calibration data (``build_report``'s dict)."""
    return [e["name"] for e in report["layers"] if e["name"] != "output" and e["messages_per_inference"] == 0]
