"""The conversion report: what the fixed-point network loses against the float actor, and how close it runs to
Loihi 2's limits. ``export`` prints it and stores it (as JSON) in the file's metadata.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import load_network
from neuroflyer.netx.rescale import Scales, float_layers, scaled_float_actions

CLIP_WARN_FRACTION = 0.01
"""Warn when a layer clips more than this fraction of its weights."""
EVAL_CHUNK = 200
"""Observations per emulated robot in the open-loop evaluation (chunks run as one batch, each from reset): one
recorded calibration episode each (200 control steps), so no robot sees the jump from one episode's end to
the next one's start, which no flight has (it showed as start-up messages far beyond 16 bits)."""


def open_loop_actions(
    path: Path,
    meta: SdnnMetadata,
    obs: np.ndarray,
    sigma_delta: str,
    thresholds=None,
    chunk: int = EVAL_CHUNK,
):
    """Actions of the fixed-point network on ``obs`` held ``steps_per_control`` steps each, plus the emulator.

    Contiguous chunks of ``chunk`` observations (one recorded episode each) run as separate robots (state
    carries over within a chunk), which keeps the evaluation fast; ``obs`` rows past the last whole chunk are
    dropped, so callers compare against the returned number of rows.
    """
    net = load_network(path)
    if thresholds is not None:
        net = net.with_thresholds(*thresholds)
    n_chunks = max(1, len(obs) // chunk)
    length = len(obs) // n_chunks
    seq = obs[: n_chunks * length].reshape(n_chunks, length, -1)
    emu = Emulator(net, batch=n_chunks, sigma_delta=sigma_delta, meta=meta, track_peaks=True)
    actions = np.stack([emu.act(seq[:, t]) for t in range(length)], axis=1)
    return actions.reshape(n_chunks * length, -1), emu


def build_report(
    path: Path,
    meta: SdnnMetadata,
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    scales: Scales,
    scaled_weights: list[np.ndarray],
    scaled_biases: list[np.ndarray],
    obs: np.ndarray,
    sigma_delta: str,
    reference_actions: np.ndarray | None = None,
    episode_length: int | None = None,
) -> dict:
    """Measure the exported file at ``path`` on the calibration observations ``obs``; JSON-ready dict.

    ``reference_actions`` are the actor's before its head (the head and the clip are the codec's); with
    ``episode_length``, each of the episodes ``obs`` holds runs as one robot (else ``EVAL_CHUNK`` steps)."""
    if reference_actions is None:
        reference_actions = float_layers(weights, biases, obs)[-1] + biases[-1]
    rescale_error = float(
        np.abs(scaled_float_actions(weights, biases, scales, obs) - reference_actions).max()
    )
    target = meta.codec.finish(reference_actions)  # the head and the clip, as the host applies them

    chunk = episode_length or EVAL_CHUNK
    actions, emu = open_loop_actions(path, meta, obs, sigma_delta, chunk=chunk)
    err = np.abs(actions - target[: len(actions)])
    actions0, _ = open_loop_actions(path, meta, obs, sigma_delta, thresholds=(0, 0), chunk=chunk)
    err0 = np.abs(actions0 - target[: len(actions0)])
    peaks, counts = emu.peaks(), emu.counts()

    layers, warnings = [], []
    names = counts.names
    for i, name in enumerate(names):
        entry = {
            "name": name,
            "peak_state": float(peaks["state"][i]),
            "state_limit": fp.STATE_LIMIT,
            "messages_per_inference": float(counts.messages[i]),
            "synops_per_inference": float(counts.synops[i]),
            "dense_macs": float(counts.dense_macs[i]),
        }
        if name != "output":
            entry.update(peak_message=float(peaks["message"][i]), message_limit=fp.MESSAGE_LIMIT)
        if i > 0:
            w = scaled_weights[i - 1]
            clipped = fp.clip_fraction(w)
            entry.update(
                max_abs_weight=float(np.abs(w).max()),
                weight_levels_used=float(np.abs(fp.quantize_8bit(w, descale=True)).max() / -fp.WEIGHT_MIN),
                weight_clip_fraction=clipped,
            )
            if clipped > CLIP_WARN_FRACTION:
                warnings.append(f"{name}: {clipped:.1%} of weights clipped to the 8-bit range")
            if i - 1 < len(scaled_biases):
                entry["bias_clip_fraction"] = fp.clip_fraction(scaled_biases[i - 1])
        reached = limits_reached(entry)
        if "state" in reached:
            warnings.append(
                f"{name}: state reached {entry['peak_state']:.2f}, beyond the 24-bit limit {fp.STATE_LIMIT:g}"
            )
        if "message" in reached:
            warnings.append(
                f"{name}: a message reached {entry['peak_message']:.2f}, beyond the 16-bit limit {fp.MESSAGE_LIMIT:g}"
            )
        layers.append(entry)
    if emu.saturated:
        warnings.append(
            f"{emu.saturated} observation entries saturated at |obs| > {meta.codec.obs_limit:.2f}"
        )

    # Where the float actor saturates, small errors vanish in the clip: report the linear region on its own.
    linear = np.abs(reference_actions[: len(err)]) < 1.0

    def stats(e: np.ndarray) -> dict:
        inside = e[linear[: len(e)]]
        return {
            "median": float(np.median(e)),
            "p99": float(np.percentile(e, 99)),
            "max": float(e.max()),
            "median_unsaturated": float(np.median(inside)) if inside.size else float("nan"),
            "p99_unsaturated": float(np.percentile(inside, 99)) if inside.size else float("nan"),
            "unsaturated_fraction": float(linear.mean()),
        }

    return {
        "n_observations": int(len(obs)),
        "sigma_delta_model": sigma_delta,
        "input_gain": float(np.min(scales.input_gain)),
        "input_scales": (np.atleast_1d(scales.input_gain) / np.min(scales.input_gain)).tolist(),
        "layer_scales": [float(np.median(s)) for s in scales.hidden],  # per neuron: the median
        "output_scale": scales.output.tolist(),
        "rescale_float_error": rescale_error,
        "open_loop_action_error": {
            f"threshold {meta.threshold:g} / input {meta.input_threshold:g}": stats(err),
            "threshold 0": stats(err0),
        },
        "synops_fraction": counts.synops_fraction,
        "dense_macs": int(counts.dense_macs.sum()),
        "input_saturated": int(emu.saturated),
        "layers": layers,
        "warnings": warnings,
    }


def limits_reached(entry: dict) -> list[str]:
    """The limits one layer of a report reached on the observations it was measured on: ``"state"`` where its
    peak state is at or beyond ``state_limit``, ``"message"`` where it has messages and its peak one is at or
    beyond ``message_limit``."""
    return [
        k for k in ("state", "message") if f"peak_{k}" in entry and entry[f"peak_{k}"] >= entry[f"{k}_limit"]
    ]


def format_report(report: dict) -> str:
    """Human-readable form of ``build_report``'s dict."""
    lines = [
        f"calibration observations: {report['n_observations']}  "
        f"(SigmaDelta model: {report['sigma_delta_model']})",
        f"input gain {report['input_gain']:.3f}, hidden scales "
        + ", ".join(f"{s:.3f}" for s in report["layer_scales"])
        + ", output scales "
        + ", ".join(f"{s:.2f}" for s in report["output_scale"]),
        f"rescaled float network vs float actor: max |diff| = {report['rescale_float_error']:.2e}",
        "layer     max|W|  levels  clipped  peak state/limit  peak msg/limit  msgs/inf  synops/inf",
    ]
    for e in report["layers"]:
        w = (
            f"{e['max_abs_weight']:6.3f}  {e['weight_levels_used']:5.0%}  {e['weight_clip_fraction']:6.2%}"
            if "max_abs_weight" in e
            else " " * 23
        )
        m = f"{e['peak_message']:6.2f} / {e['message_limit']:.0f}" if "peak_message" in e else " " * 10
        lines.append(
            f"{e['name']:8s}  {w}  {e['peak_state']:7.2f} / {e['state_limit']:.0f}     {m}      "
            f"{e['messages_per_inference']:7.1f}  {e['synops_per_inference']:9.1f}"
        )
    macs = report.get("dense_macs")
    of = f"the dense network's {macs:,} MACs" if macs else "the dense network's MACs"
    lines.append(f"synaptic ops: {report['synops_fraction']:.1%} of {of}")
    lines.append("open-loop |action error| vs float actor (actions in [-1, 1]):")
    for name, s in report["open_loop_action_error"].items():
        lines.append(
            f"  {name:28s} median {s['median']:.4f}  p99 {s['p99']:.4f}  max {s['max']:.4f}   "
            f"where |float| < 1 ({s['unsaturated_fraction']:.0%}): "
            f"median {s['median_unsaturated']:.4f}  p99 {s['p99_unsaturated']:.4f}"
        )
    check = report.get("check")
    if check:
        e = check["action_error"]
        bad = check["violations_total"]
        lines.append(
            f"on the {check['on']} ({check['episodes']} x {check['steps']} steps): |action error| p99 {e['p99']:.4f} "
            f"median {e['median']:.4f} max {e['max']:.4f}; {bad} limit violations; "
            f"{check['saturated_fraction']:.2%} of entries saturated; synaptic ops {check['synops_per_lava_step']:.0f} "
            f"per Lava step, {check['synops_per_action']:.0f} per action; hidden vThMant {check['vth_mant']}"
            + (f" (they add p99 {check['added_error']['p99']:.4f})" if "added_error" in check else "")
        )
    for w in report["warnings"]:
        lines.append(f"WARNING: {w}")
    return "\n".join(lines)
