"""The precision levers of the ANN -> SDNN conversion as command-line options (``export``, ``finetune``, ``sweep``).

Each default was chosen by flying the chip model closed loop on random goals used neither in calibration nor in
evaluation (seeds 300000 and up; see ``models/policies/README.md`` for the figures). ``--plain`` gives the
conversion as it was before the levers existed, the baseline of the frontier.
"""

from __future__ import annotations

import argparse
import dataclasses

from neuroflyer.apps import bounds

DEFAULTS = {
    "input_threshold": 0.0,
    "ramp_steps": 8,
    "preroll": True,
    "output_trim": True,
    "obs_limit": 1.1,
    "input_gain": 24.0,
    "neuron_scales": True,
    "state_target": 30.0,
    "dither": None,
}
"""The levers' defaults (the plain conversion: input threshold = hidden, no ramp, no trim, no saturation
lever, one scale per layer, states to 24). The host saturates |obs| at 1.1, which bounds the hidden states,
before a gain of 24, whose own 12-bit point is 1.33: 24 keeps the fastest change seen in flight (0.28 per
control step, a roll rate) inside a 16-bit input message (24 x 0.28 = 6.7 < 8). Each hidden neuron's states
may reach 0.8 x 30 on the calibration flights (the 24-bit limit is 32; unseen flights reached 1.15 x their
calibrated peak). The dither (None: ``netx.dither.default_dither``, 0.0035 at threshold 0.1) follows the hidden
threshold."""

PLAIN = {
    "input_threshold": None,
    "ramp_steps": 0,
    "preroll": False,
    "output_trim": False,
    "obs_limit": None,
    "input_gain": None,
    "neuron_scales": False,
    "state_target": 24.0,
    "dither": 0.0,
}
"""What ``--plain`` sets: the conversion before the levers (what ``export`` wrote before issue 12)."""


def with_levers(config, levers: dict):
    """``config`` (a ``ConversionConfig``) with ``levers`` (``DEFAULTS``, ``PLAIN`` or ``precision_kwargs``)
    applied; the state target goes into its ``limits``."""
    from neuroflyer.netx.rescale import ScaleLimits

    levers = dict(levers)
    limits = dataclasses.replace(config.limits or ScaleLimits(), state_target=levers.pop("state_target"))
    return dataclasses.replace(config, limits=limits, **levers)


def _thresholds(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"expected one threshold per hidden layer (2), got {text!r}")
    return values


def _limit(text: str) -> float | None:
    return None if text.lower() in ("none", "off", "0") else float(text)


def add_precision_args(parser: argparse.ArgumentParser) -> None:
    """The lever options (the hidden ``--threshold``, ``--input-threshold`` and ``--steps-per-control`` are
    the exporter's own)."""
    g = parser.add_argument_group("precision levers (defaults chosen by closed-loop measurement)")
    g.add_argument(
        "--layer-thresholds",
        type=bounds.numbers(bounds.THRESHOLD, count=2),
        default=None,
        metavar="T1,T2",
        help="threshold of each hidden layer (default: --threshold for both)",
    )
    g.add_argument(
        "--ramp-steps",
        type=bounds.RAMP_STEPS,
        default=None,
        help=f"start-up ramp over this many Lava steps, 0 for none (default {DEFAULTS['ramp_steps']})",
    )
    g.add_argument(
        "--preroll",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="feed the ramp before the first control step, so the first action answers the whole first "
        "observation (default on)",
    )
    g.add_argument(
        "--output-trim",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="trim the host's output bias to the ANN's action at the goal (default on)",
    )
    g.add_argument(
        "--obs-limit",
        type=bounds.optional(bounds.OBS_LIMIT),
        default=argparse.SUPPRESS,
        help=f"saturate |obs| here before the input gain, which then rises to match; 'none' calibrates the "
        f"gain on the raw observations (default {DEFAULTS['obs_limit']})",
    )
    g.add_argument(
        "--neuron-scales",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="one scale per hidden neuron instead of one per layer (default on)",
    )
    g.add_argument(
        "--dither",
        type=bounds.DITHER,
        default=None,
        metavar="AMP",
        help="the host's dither of the observation's rotation entries, +-AMP flipping every control step, 0 "
        "for none (default 0.0035 at vThMant 6, in proportion to the largest hidden vThMant)",
    )
    g.add_argument(
        "--plain",
        action="store_true",
        help="the conversion without the levers (input threshold = --threshold, no ramp, trim, saturation, "
        "per-neuron scales or dither), unless an option above says otherwise",
    )


def precision_kwargs(args: argparse.Namespace) -> dict:
    """``ConversionConfig`` fields for the levers: each option given, else ``--plain``'s or the default."""
    base = PLAIN if getattr(args, "plain", False) else DEFAULTS
    given = {
        "ramp_steps": getattr(args, "ramp_steps", None),
        "preroll": getattr(args, "preroll", None),
        "output_trim": getattr(args, "output_trim", None),
        "neuron_scales": getattr(args, "neuron_scales", None),
        "dither": getattr(args, "dither", None),
    }
    out = {k: (base[k] if v is None else v) for k, v in given.items()}
    out["obs_limit"] = getattr(args, "obs_limit", base["obs_limit"])
    given_gain = getattr(args, "input_gain", None)
    # The default gain belongs to the default limit; a limit of one's own gets that limit's own gain.
    default_gain = base["input_gain"] if out["obs_limit"] == base["obs_limit"] else None
    out["input_gain"] = default_gain if given_gain is None else given_gain
    if getattr(args, "input_threshold", None) is None:
        out["input_threshold"] = base["input_threshold"]
    else:
        out["input_threshold"] = args.input_threshold
    out["layer_thresholds"] = getattr(args, "layer_thresholds", None)
    given_target = getattr(args, "state_target", None)
    out["state_target"] = base["state_target"] if given_target is None else given_target
    return out
