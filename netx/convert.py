"""The conversion pipeline: a torch ReLU MLP actor -> a netx SDNN file, by the stages of a ``ConversionRecipe``
(``netx.recipe``, whose docstring lists them) run in order here and nowhere else.

Each stage has its own home: the actor's layout (``netx.actor_layout``), the fit/check split, saturation, check
runs and error-budget thresholds (``netx.fit``), the scales (``netx.neuron_scales``, ``netx.rescale``), lava-dl's
blocks (``netx.blocks``), the trim (``models.trim``) and the report (``netx.conversion_report``). Whatever the
recipe allows beyond Loihi 2's limits reaches the caller as a ``ConversionWarning`` and in ``meta.report``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.actor_layout import ActorLayout, actions_of, actor_layout
from neuroflyer.netx.blocks import build_blocks, export_blocks
from neuroflyer.netx.conversion_report import build_report
from neuroflyer.netx.dither import default_dither
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.fit import (
    Calibration,
    balance,
    check_run,
    fit_thresholds,
    flown_actions,
    meets,
    saturate,
    split_calibration,
    with_hidden_thresholds,
)
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.layer_bias import corrected_biases
from neuroflyer.netx.metadata import SdnnMetadata, write_metadata
from neuroflyer.netx.network import NetxNetwork, load_network
from neuroflyer.netx.neuron_scales import neuron_scales
from neuroflyer.netx.output_bias import correct_bias, trim
from neuroflyer.netx.recipe import AUTO, DEFAULT, ConversionRecipe, as_recipe
from neuroflyer.netx.rescale import ScaleLimits, Scales, SdnnTarget, apply_scales, choose_scales
from neuroflyer.netx.sigma_delta import CORRECTED
from neuroflyer.netx.threshold_score import score_thresholds


class ConversionWarning(UserWarning):
    """A conversion that the recipe allowed although it reaches beyond a limit or misses its error budget."""


def convert(
    actor,
    out: str | Path,
    recipe: ConversionRecipe | str = DEFAULT,
    calibration: np.ndarray | None = None,
    *,
    rollout=None,
    source_sha256: str = "",
    source_path: str = "",
) -> Path:
    """Convert a torch ReLU MLP ``actor`` into the netx file ``out`` by ``recipe``; returns ``out``.

    Args:
        actor: ``nn.Sequential`` of exactly ``nn.Linear`` and ``nn.ReLU`` (any depth and widths), float32,
            optionally ending in ``nn.Tanh`` (the host applies it after decoding).
        out: the file to write, in an existing folder; not a link, nor in the package's data (the shipped
            files). Written whole or not at all: a failed conversion leaves what was there.
        recipe: the conversion (``DEFAULT``: fitted to the actor), or a preset's name (``netx.recipe.PRESETS``).
        calibration: (n, obs_dim) observations the actor sees (one sequence), or (episodes, steps, obs_dim)
            equally long episodes, whose boundaries no per-step change is counted across; the recipe's
            ``check_fraction`` of them is held out to check the limits and the error budget.
        rollout: what the finetune stage (``recipe.finetune_rounds`` > 0) flies the SDNN in: a Gymnasium id
            or ``gymnasium.Env``, or a callable (``netx.finetune.distil``); None: it trains on the fit
            episodes alone.
        source_sha256, source_path: provenance recorded in the file.

    Raises:
        NetxError: not such an actor, a bad recipe or calibration, weights that saturate without rescaling,
            a layer the thresholds silence, or a limit the check episodes violate (unless the recipe allows it).
        OutputPathError: ``out`` cannot be written (see above).
    """
    from neuroflyer.atomic import atomic_path
    from neuroflyer.paths import HDF5, check_destination

    recipe = as_recipe(recipe)
    out = check_destination(out, "out", HDF5)  # before any work: not the package's data, no link, a folder
    if calibration is None:
        raise NetxError(
            "convert needs calibration: observations the actor sees, (n, obs_dim) or (episodes, steps, obs_dim) "
            "(for an Astrobee actor, `neuroflyer export` flies them)"
        )
    with atomic_path(out) as tmp:  # a failed conversion leaves the file that was there
        convert_actor(actor, calibration, tmp, recipe, source_sha256, source_path, rollout=rollout)
    return out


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
    actor,
    calibration: np.ndarray,
    out_path: str | Path,
    recipe: ConversionRecipe | str = DEFAULT,
    source_sha256: str = "",
    source_path: str = "",
    rollout=None,
) -> Converted:
    """Convert ``actor`` by ``recipe`` into the netx file ``out_path``, calibrated on ``calibration``
    (``convert``'s arguments); returns the file, its metadata and its scales."""
    recipe = as_recipe(recipe)
    fly = None
    if rollout is not None:  # before any work: a rollout no stage would fly is a mistake, not a no-op
        from neuroflyer.netx.finetune.distil import rollout_of

        if not (recipe.finetune_rounds or recipe.score_episodes):
            raise NetxError(
                "a rollout is flown only by the finetune stage and the threshold score; the recipe's "
                "finetune_rounds and score_episodes are 0"
            )
        fly = rollout_of(rollout, recipe.finetune_episodes, recipe.sigma_delta)
    elif recipe.score_episodes:
        raise NetxError("the recipe's score_episodes judge thresholds by a rollout; give convert a rollout")
    layout = actor_layout(actor)
    cal = split_calibration(calibration, layout.obs_dim, recipe.check_fraction)
    out_path = Path(out_path)
    n_hidden = len(layout.weights) - 1
    vths = [fp.threshold_mant(t) for t in recipe.hidden_thresholds(n_hidden)]
    input_threshold = recipe.threshold if recipe.input_threshold is None else recipe.input_threshold
    vth_in = fp.threshold_mant(input_threshold)
    fit_pre = actions_of(layout.body, cal.fit)  # the torch module itself is the reference, not our copy
    judged = cal.judged
    checking = cal.check is not None or recipe.fits_thresholds
    judged_pre = actions_of(layout.body, judged.reshape(-1, layout.obs_dim)).reshape(*judged.shape[:2], -1)

    def check(net: NetxNetwork, meta: SdnnMetadata, finest=None) -> dict:
        return check_run(net, meta, judged, meta.codec.finish(judged_pre), recipe.sigma_delta, finest)

    def finest_actions(net: NetxNetwork, meta: SdnnMetadata) -> np.ndarray:
        """``net``'s actions with no dead band: what the threshold search measures each rung against."""
        return flown_actions(with_hidden_thresholds(net, [0] * n_hidden), meta, judged, recipe.sigma_delta)[0]

    shrink, refits = 1.0, recipe.refits if cal.check is not None and recipe.input_gain == AUTO else 0
    for attempt in range(refits + 1):
        scales, meta, sw, sb = export(
            layout, cal, recipe, vths, vth_in, fit_pre, out_path, shrink, source_sha256, source_path
        )
        run = check(load_network(out_path), meta) if attempt < refits else None
        if run is None or (run["violations_total"] == 0 and run["peak_fraction"] <= recipe.check_margin):
            break
        shrink *= recipe.refit_shrink
    tried, scored = [], []
    if recipe.fits_thresholds:
        net = load_network(out_path)
        finest = finest_actions(net, meta)
        mants, tried = fit_thresholds(
            lambda m: check(with_hidden_thresholds(net, m), meta, finest), n_hidden, recipe.action_error
        )
        if recipe.score_episodes:
            from neuroflyer.netx.finetune.netx_file import read_params

            params, episodes = read_params(out_path)[0], recipe.score_episodes
            mants, scored = score_thresholds(params, mants, tried, fly, episodes, recipe.score_slack)
        if list(mants) != vths:
            vths = list(mants)
            scales, meta, sw, sb = export(
                layout, cal, recipe, vths, vth_in, fit_pre, out_path, shrink, source_sha256, source_path
            )
    if recipe.output_trim:
        at_zero = actions_of(layout.body, np.zeros((1, layout.obs_dim)))[0]
        meta.codec = trim(load_network(out_path), meta, at_zero, recipe.sigma_delta)
    elif recipe.bias_correction:
        episodes = cal.fit_episodes
        ann = fit_pre.reshape(*episodes.shape[:2], -1)
        meta.codec = correct_bias(load_network(out_path), meta, episodes, ann, recipe.sigma_delta)
    finetuned = None
    if recipe.finetune_rounds:
        from neuroflyer.netx.finetune.distil import finetune_stage

        meta, params, finetuned = finetune_stage(
            layout.body, out_path, meta, cal, check, recipe, rollout, latent=(sw, sb)
        )
        sw, sb = params.weights, params.biases
    meta.report = build_report(
        out_path,
        meta,
        layout.weights,
        layout.biases,
        scales,
        sw,
        sb,
        cal.fit,
        recipe.sigma_delta,
        fit_pre,
        cal.fit_length,
    )
    if finetuned is not None:
        meta.report["finetune"] = finetuned
    silent = silent_layers(meta.report)
    if silent:
        out_path.unlink(missing_ok=True)
        raise NetxError(
            f"threshold {meta.threshold:g} (input {meta.input_threshold:g}) silences {', '.join(silent)}: "
            f"no message on the {len(cal.fit)} calibration observations, so the network would never react to "
            "them; lower the threshold"
        )
    if checking:
        net = load_network(out_path)
        finest = finest_actions(net, meta) if recipe.fits_thresholds else None
        judge(meta, check(net, meta, finest), recipe, tried, cal, shrink, out_path)
        if scored:
            meta.report["check"]["thresholds_scored"] = scored
    for text in meta.report["warnings"]:
        warnings.warn(f"{out_path}: {text}", ConversionWarning, stacklevel=3)
    with h5py.File(out_path, "r+") as h5:
        write_metadata(h5, meta)
    return Converted(path=out_path, meta=meta, scales=scales)


def export(
    layout: ActorLayout, cal: Calibration, recipe, vths, vth_in, fit_pre, out_path: Path, shrink, sha, src
):
    """The saturate, scale and export stages: the file at ``out_path``; its scales, metadata (no report yet)
    and scaled weights and biases."""
    weights, biases = layout.weights, layout.biases
    input_gain, calib, host_limit = saturate(recipe, cal, shrink)
    scales = scale(recipe, weights, biases, calib, input_gain, cal.fit_length, vths[0], vth_in, shrink)
    if recipe.rescale and recipe.neuron_scales and recipe.balance_scales:
        scales = balance(weights, biases, scales, calib, layout.head)
    sw, sb = apply_scales(weights, biases, scales)
    if not recipe.rescale:
        for i, arr in enumerate([*sw, *sb]):
            if np.abs(arr).max() > fp.WEIGHT_LIMIT:
                what = f"layer {i + 1} weights" if i < len(sw) else f"layer {i - len(sw) + 1} biases"
                raise NetxError(
                    f"{what} reach {np.abs(arr).max():.3f}, beyond the 8-bit range +-{fp.WEIGHT_LIMIT:.3f}; "
                    "they would saturate. Convert with rescaling enabled."
                )
    if recipe.layer_bias_correction:
        sb = corrected_biases(sw, sb, calib * np.asarray(scales.input_gain), ScaleLimits().weight)
    codec = host_codec(recipe, layout, scales, host_limit, vths)
    if not codec.clip_actions:  # the actor's own range, as the report and the user read it
        finished = codec.finish(fit_pre)
        codec = codec.replace(action_low=finished.min(axis=0), action_high=finished.max(axis=0))
    meta = SdnnMetadata(
        obs_dim=layout.obs_dim,
        action_dim=layout.action_dim,
        layer_scales=tuple(float(np.median(s)) for s in scales.hidden),
        threshold=vths[0] / fp.WEIGHT_SCALE,
        input_threshold=vth_in / fp.WEIGHT_SCALE,
        codec=codec,
        hidden_thresholds=tuple(v / fp.WEIGHT_SCALE for v in vths),
        sigma_delta_model=recipe.sigma_delta,
        # Scales searched and trimmed on a SigmaDelta model no chip is known to run (netx.sigma_delta).
        chip_unverified="corrected_sigma_delta" if recipe.sigma_delta == CORRECTED else "",
        source_sha256=sha,
        source_path=str(src),
    )
    meta.codec.check(meta.obs_dim, meta.action_dim)
    blocks = build_blocks(sw, sb, tuple(v / fp.WEIGHT_SCALE for v in vths), vth_in / fp.WEIGHT_SCALE)
    export_blocks(blocks, out_path, meta)
    return scales, meta, sw, sb


def scale(
    recipe, weights, biases, calib, input_gain, episode_length, vth_mant, input_vth_mant, shrink=1.0
) -> Scales:
    """The scale stage: the rescaling factors within the recipe's limits (times ``shrink``) on ``calib``."""
    limits = ScaleLimits(
        state_target=recipe.state_target * shrink,
        message_target=recipe.message_target * shrink,
        max_input_gain=recipe.max_input_gain,
        startup_messages=not recipe.ramp_steps,  # the ramp spreads the first step: it no longer bounds them
    )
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
    gain = 1.0 if recipe.input_gain in (None, AUTO) else float(recipe.input_gain)
    return Scales(gain, (1.0,) * (len(weights) - 1), np.ones(weights[-1].shape[0]))


def host_codec(recipe, layout: ActorLayout, scales: Scales, host_limit: float, vths) -> HostCodec:
    """The export stage's host codec: the scale stage's gain and output scale, the actor's output bias and
    head, the saturate stage's limit (0: none), the recipe's dither (for hidden vThMants ``vths``) and clip."""
    signs = np.zeros(0) if recipe.dither_signs is None else np.asarray(recipe.dither_signs, dtype=np.float64)
    dither = float(default_dither(vths) if recipe.dither is None else recipe.dither) if signs.size else 0.0
    if signs.size and signs.size != layout.obs_dim:
        raise NetxError(
            f"the recipe's {signs.size} dither signs do not fit the actor's {layout.obs_dim} inputs"
        )
    clip = recipe.action_clip
    gains = np.atleast_1d(np.asarray(scales.input_gain, dtype=np.float64))
    common = float(gains.min())  # per-entry gains (netx.fit.entry_scales): the common one, times s_j >= 1
    return HostCodec(
        input_gain=common,
        input_scales=gains / common if gains.size > 1 else np.zeros(0),
        output_scale=scales.output,
        output_bias=layout.biases[-1].copy(),
        obs_limit=min(host_limit or np.inf, fp.saturation_point(common)),
        dither=dither,
        dither_signs=signs,
        ramp_steps=int(recipe.ramp_steps),
        preroll=bool(recipe.preroll and recipe.ramp_steps),
        steps_per_control=int(recipe.steps_per_control),
        head=layout.head,
        clip_actions=clip is not None,
        action_low=np.full(1, -1.0 if clip is None else float(clip[0])),
        action_high=np.full(1, 1.0 if clip is None else float(clip[1])),
    )


def judge(meta: SdnnMetadata, run: dict, recipe: ConversionRecipe, tried, cal: Calibration, shrink, out_path):
    """The report stage on the check episodes: ``run`` into ``meta.report["check"]``, its warnings added; a
    violated limit refused (the file removed) unless ``recipe.allow_violations``."""
    run = dict(run, on="check episodes" if cal.check is not None else "fit episodes", target_shrink=shrink)
    run["thresholds_tried"] = [
        {
            "vth_mant": t["vth_mant"],
            "p99": t["action_error"]["p99"],
            "added_p99": t["added_error"]["p99"],
            "violations": t["violations_total"],
            "synops_per_action": t["synops_per_action"],
        }
        for t in tried
    ]
    meta.report["check"] = run
    where = run["on"]
    bad = {k: v for k, v in run["violations"].items() if v["messages"] or v["states"]}
    if bad:
        text = ", ".join(f"{k} {v['messages']} messages / {v['states']} states" for k, v in bad.items())
        line = f"on the {where}, values beyond 16-bit messages or 24-bit states: {text}"
        if not recipe.allow_violations:
            out_path.unlink(missing_ok=True)
            raise NetxError(f"{line}; refused (the recipe's allow_violations converts it anyway)")
        meta.report["warnings"].append(line)
    if run["saturated_fraction"]:
        meta.report["warnings"].append(
            f"on the {where}, {run['saturated_fraction']:.2%} of observation entries saturated at "
            f"|obs| > {meta.codec.obs_limit:.3g}"
        )
    if recipe.fits_thresholds and not run["violations_total"] and not meets(run, recipe.action_error):
        meta.report["warnings"].append(
            f"on the {where}, the thresholds {run['vth_mant']} add a p99 of {run['added_error']['p99']:.4f} to "
            f"the open-loop action error, over the budget {recipe.action_error:g}"
        )


def silent_layers(report: dict) -> list[str]:
    """Spiking layers that sent no message at all on the calibration data (``build_report``'s dict)."""
    return [e["name"] for e in report["layers"] if e["name"] != "output" and e["messages_per_inference"] == 0]
