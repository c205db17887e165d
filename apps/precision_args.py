"""The conversion recipe's fields as command-line options (``export``, ``finetune``, ``sweep``).

Every option defaults to None, meaning the recipe's value: ``netx.recipe.ASTROBEE`` (these are Astrobee's
commands), or ``netx.recipe.PLAIN`` with ``--plain``. A given option replaces that one field.
"""

from __future__ import annotations

import argparse

from neuroflyer.apps import bounds
from neuroflyer.netx.recipe import ASTROBEE, PLAIN, ConversionRecipe

NO_LIMIT = "none"
"""What ``--obs-limit none`` parses to: no saturation on the host (the recipe's None)."""


def _thresholds(text: str) -> tuple[float, ...]:
    """One threshold per hidden layer, each within ``bounds.THRESHOLD``."""
    return tuple(float(v) for v in bounds.numbers(bounds.THRESHOLD)(text).split(",") if v.strip())


_thresholds.bound = bounds.THRESHOLD


def _limit(text: str) -> float | str:
    value = bounds.optional(bounds.OBS_LIMIT)(text)
    return NO_LIMIT if value is None else value


_limit.bound = bounds.OBS_LIMIT


def add_recipe_args(parser: argparse.ArgumentParser) -> None:
    """One option per recipe field a user tunes; help gives ``ASTROBEE``'s value."""
    d = ASTROBEE
    parser.add_argument(
        "--threshold", type=bounds.THRESHOLD, help=f"hidden delta threshold (default {d.threshold})"
    )
    parser.add_argument(
        "--input-threshold",
        type=bounds.THRESHOLD,
        help=f"input layer threshold (default {d.input_threshold}: every change is sent; --plain: --threshold)",
    )
    parser.add_argument(
        "--steps-per-control",
        type=bounds.STEPS_PER_CONTROL,
        help=f"Lava steps per control step (default {d.steps_per_control})",
    )
    parser.add_argument(
        "--input-gain",
        type=bounds.INPUT_GAIN,
        help="fixed input gain (default: calibrated on the observations, at most "
        f"{d.max_input_gain:g}; with --obs-limit, that limit's own)",
    )
    parser.add_argument(
        "--no-rescale",
        dest="rescale",
        action="store_const",
        const=False,
        help="export the weights unscaled (must fit 8 bit)",
    )
    parser.add_argument(
        "--greedy-scales",
        dest="search_scales",
        action="store_const",
        const=False,
        help="per-layer scales: the largest the limits allow, without the search (needs --no-neuron-scales)",
    )
    parser.add_argument(
        "--state-target",
        type=bounds.STATE_TARGET,
        help=f"largest calibrated state (24-bit limit 32; default {d.state_target:g}, per neuron at "
        f"{d.neuron_margin} of it; --plain: {PLAIN.state_target:g})",
    )
    parser.add_argument(
        "--message-target",
        type=bounds.MESSAGE_TARGET,
        help=f"largest calibrated per-step change (16-bit limit 8; default {d.message_target}); 'inf' ignores "
        "the width (simulation only)",
    )
    parser.add_argument(
        "--calibration-seeds",
        type=bounds.EPISODES,
        help=f"random-goal episodes to record (default {d.calibration_seeds})",
    )
    g = parser.add_argument_group("precision levers (defaults chosen by closed-loop measurement)")
    g.add_argument(
        "--layer-thresholds",
        type=_thresholds,
        metavar="T1,T2",
        help="threshold of each hidden layer (default: --threshold for every one)",
    )
    g.add_argument(
        "--ramp-steps",
        type=bounds.RAMP_STEPS,
        help=f"start-up ramp over this many Lava steps, 0 for none (default {d.ramp_steps})",
    )
    g.add_argument(
        "--preroll",
        action=argparse.BooleanOptionalAction,
        help="feed the ramp before the first control step, so the first action answers the whole first "
        "observation (default on)",
    )
    g.add_argument(
        "--output-trim",
        action=argparse.BooleanOptionalAction,
        help="trim the host's output bias to the ANN's action at the goal (default on)",
    )
    g.add_argument(
        "--obs-limit",
        type=_limit,
        help="saturate |obs| here before the input gain, which then rises to match; 'none' calibrates the "
        "gain on the raw observations (default none)",
    )
    g.add_argument(
        "--neuron-scales",
        action=argparse.BooleanOptionalAction,
        help="one scale per hidden neuron instead of one per layer (default on)",
    )
    g.add_argument(
        "--dither",
        type=bounds.DITHER,
        metavar="AMP",
        help="the host's dither of the observation's rotation entries, +-AMP flipping every control step, 0 "
        "for none (default 0.0035 at vThMant 6, in proportion to the largest hidden vThMant)",
    )
    g.add_argument(
        "--plain",
        action="store_true",
        help="start from the conversion without the levers (netx.recipe.PLAIN: input threshold = --threshold, "
        "no ramp, trim, per-neuron scales or dither), then apply the options above",
    )


FIELDS = (
    "threshold",
    "input_threshold",
    "steps_per_control",
    "input_gain",
    "rescale",
    "search_scales",
    "state_target",
    "message_target",
    "calibration_seeds",
    "layer_thresholds",
    "ramp_steps",
    "preroll",
    "output_trim",
    "obs_limit",
    "neuron_scales",
    "dither",
    "sigma_delta",
)
"""The recipe fields the options set (``--sigma-delta`` is shared with the commands that fly)."""


def recipe_from_args(args: argparse.Namespace) -> ConversionRecipe:
    """``ASTROBEE`` (``PLAIN`` with ``--plain``) with each given option's field replaced, checked.

    A ``--obs-limit`` other than the base's without ``--input-gain`` also clears the base's input gain, which
    belongs to its own limit: that limit then gets its own gain (``netx.recipe.ConversionRecipe.input_gain``).
    """
    base = PLAIN if getattr(args, "plain", False) else ASTROBEE
    changes = {f: getattr(args, f) for f in FIELDS if getattr(args, f, None) is not None}
    if changes.get("obs_limit") == NO_LIMIT:
        changes["obs_limit"] = None
    if "obs_limit" in changes and changes["obs_limit"] != base.obs_limit:
        changes.setdefault("input_gain", None)
    recipe = base.replace(**changes)
    recipe.check()
    return recipe
