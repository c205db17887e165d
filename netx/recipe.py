"""The one conversion recipe: a ReLU MLP actor -> a netx SDNN file, in six ordered stages.

::

    calibrate   observations the actor sees (given, or recorded flying Astrobee); episodes bound the changes
    saturate    the host's |obs| limit and the input gain c (fixed, the limit's own, or calibrated)
    scale       ReLU-homogeneous rescaling: one scale per hidden neuron (or per layer), within 8-bit weights,
                24-bit states and 16-bit messages on the calibration observations
    export      thresholds, the host codec (ramp, pre-roll, K, dither) and lava-dl's blocks into ``layer/``
    trim        the host's output bias, so the SDNN's steady action at obs = 0 is the ANN's (``models.trim``)
    report      the open-loop report on the calibration observations; a layer that never sends is refused

``ConversionRecipe()`` is ``DEFAULT``, the tuned recipe ``neuroflyer export`` uses; ``PLAIN`` is the conversion
without the precision levers. Each field belongs to one stage (``STAGES``); a command-line flag only
replaces a field (``dataclasses.replace``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from torch import nn

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.dither import DITHER_SIGNS, default_dither
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.rescale import ScaleLimits
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, check_model


@dataclass(frozen=True)
class ConversionRecipe:
    """Every choice of the conversion, by stage (defaults: the tuned recipe, ``DEFAULT``)."""

    # calibrate
    calibration_seeds: int = 400
    """Random-goal episodes flown by the float actor when no calibration observations are given (Astrobee
    actors only; with 100 the states of unseen goals rose 1.26x above the calibrated peak, with 400 1.15x)."""
    # saturate
    obs_limit: float | None = 1.1
    """The host saturates |obs| here before the gain, and the scales are calibrated on what it then feeds;
    None: no saturation beyond the input neuron's own 12-bit point."""
    input_gain: float | None = 24.0
    """Fixed input gain c (24 keeps the fastest change in flight, 0.28 per control step, inside a 16-bit input
    message); None: the gain whose own 12-bit point is ``obs_limit``, or without a limit the calibrated one."""
    max_input_gain: float = 4.0
    """Cap on the calibrated gain (used only where ``input_gain`` and ``obs_limit`` are both None)."""
    # scale
    rescale: bool = True
    """Rescale layers by ReLU homogeneity; without it weights beyond the 8-bit range are an error."""
    neuron_scales: bool = True
    """One scale per hidden neuron, each as large as its own limits allow (``netx.neuron_scales``); False: one
    per layer (``netx.rescale``)."""
    neuron_margin: float = 0.8
    """Fraction of ``state_target`` each neuron's state may reach with ``neuron_scales`` (0.8 kept 200 unseen
    goals of the shipped policy inside 24 bits)."""
    search_scales: bool = True
    """With per-layer scales: search them for the smallest quantized error (False: the largest allowed)."""
    state_target: float = 30.0
    """Largest |state| on the calibration observations (the 24-bit limit is 32)."""
    message_target: float = 7.5
    """Largest per-step change on the calibration observations (the 16-bit limit is 8); inf ignores the width
    (simulation only)."""
    sigma_delta: str = DEFAULT_MODEL
    """SigmaDelta model the scale search emulates and the trim and report are measured with."""
    # export
    threshold: float = 0.1
    """Delta threshold of the hidden layers in activation units (slayer floors it to 1/64: 0.1 -> 6/64)."""
    layer_thresholds: tuple[float, ...] | None = None
    """Threshold of each hidden layer; None gives every hidden layer ``threshold``."""
    input_threshold: float | None = 0.0
    """Threshold of the input Delta layer in units of c * obs (0: every change is sent); None: ``threshold``."""
    steps_per_control: int = 4
    """K, Lava steps per control step with the observation held (at least the Dense delays + 1)."""
    ramp_steps: int = 8
    """R, the host's start-up ramp in Lava steps (``netx.host``); 0: none."""
    preroll: bool = True
    """The ramp comes before the episode's first control step, not inside it."""
    dither: float | None = None
    """Amplitude of the host's dither; None: ``netx.dither.default_dither`` of the hidden thresholds'
    mantissas (0.0035 at 6/64); 0: none."""
    dither_signs: tuple[float, ...] | None = None
    """Per observation entry, the dither's sign; None: Astrobee's (``netx.dither.DITHER_SIGNS``) for a 12-entry
    observation, none for any other (so no dither)."""
    # trim
    output_trim: bool = True
    """Set the host's output bias so the SDNN's steady action at obs = 0 is the ANN's."""

    def replace(self, **changes) -> ConversionRecipe:
        """This recipe with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def hidden_thresholds(self, n_hidden: int) -> tuple[float, ...]:
        """The threshold of each of ``n_hidden`` hidden layers."""
        if self.layer_thresholds is None:
            return (float(self.threshold),) * n_hidden
        if len(self.layer_thresholds) != n_hidden:
            raise NetxError(
                f"layer thresholds need one per hidden layer ({n_hidden}), got {self.layer_thresholds}"
            )
        return tuple(float(t) for t in self.layer_thresholds)

    def limits(self) -> ScaleLimits:
        """The scale stage's bounds (the ramp spreads the first step, so it no longer bounds the scales)."""
        return ScaleLimits(
            state_target=self.state_target,
            message_target=self.message_target,
            max_input_gain=self.max_input_gain,
            startup_messages=not self.ramp_steps,
        )

    def host_codec(self, obs_dim, input_gain, output_scale, output_bias, host_limit, vth_mants) -> HostCodec:
        """The export stage's host codec: the scale stage's gain and output scale, the actor's output bias, the
        saturate stage's limit (0: none), and the dither for the hidden layers' vThMant ``vth_mants``."""
        if self.dither_signs is not None:
            signs = np.asarray(self.dither_signs, dtype=np.float64)
        else:
            signs = DITHER_SIGNS if obs_dim == len(DITHER_SIGNS) else np.zeros(0)
        dither = (
            float(default_dither(vth_mants) if self.dither is None else self.dither) if signs.size else 0.0
        )
        return HostCodec(
            input_gain=input_gain,
            output_scale=output_scale,
            output_bias=output_bias,
            obs_limit=min(host_limit or np.inf, fp.saturation_point(input_gain)),
            dither=dither,
            dither_signs=signs,
            ramp_steps=int(self.ramp_steps),
            preroll=bool(self.preroll and self.ramp_steps),
            steps_per_control=int(self.steps_per_control),
        )

    def check(self) -> None:
        """Raise ``NetxError`` for a recipe no conversion can use (before any work starts)."""
        from neuroflyer.netx.convert import threshold_mant

        threshold_mant(self.threshold, "threshold")
        for t in self.layer_thresholds or ():
            threshold_mant(t, "layer threshold")
        if self.input_threshold is not None:
            threshold_mant(self.input_threshold, "input threshold")
        for name, low in (("calibration_seeds", 1), ("steps_per_control", 1), ("ramp_steps", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise NetxError(f"{name.replace('_', ' ')} must be an integer >= {low}, got {value}")
        for name in ("obs_limit", "input_gain", "max_input_gain", "neuron_margin", "state_target"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise NetxError(f"{name.replace('_', ' ')} must be a positive number, got {value}")
        if self.dither is not None and not (np.isfinite(self.dither) and self.dither >= 0):
            raise NetxError(f"dither must be a number >= 0, got {self.dither}")
        if self.state_target > fp.STATE_LIMIT:
            raise NetxError(f"state target must be in (0, {fp.STATE_LIMIT:g}], got {self.state_target}")
        if not self.message_target > 0:  # inf is allowed: it ignores the message width (simulation only)
            raise NetxError(f"message target must be > 0, got {self.message_target}")
        if not self.search_scales and self.neuron_scales and self.rescale:
            raise NetxError("greedy scales choose one scale per layer: use them without per-neuron scales")
        check_model(self.sigma_delta)


DEFAULT = ConversionRecipe()
"""The tuned recipe, each value chosen by flying closed loop on goals used neither in calibration nor in
evaluation (``models/policies/README.md``)."""

PLAIN = DEFAULT.replace(
    obs_limit=None,
    input_gain=None,
    neuron_scales=False,
    state_target=24.0,
    input_threshold=None,
    ramp_steps=0,
    preroll=False,
    dither=0.0,
    output_trim=False,
)
"""The conversion without the precision levers: calibrated gain, one scale per layer, states to 24, input
threshold = hidden, no saturation, ramp, dither or trim."""

LEVERS = tuple(
    f.name for f in dataclasses.fields(PLAIN) if getattr(PLAIN, f.name) != getattr(DEFAULT, f.name)
)
"""The fields ``PLAIN`` sets apart from ``DEFAULT``: the precision levers."""


def without_levers(recipe: ConversionRecipe) -> ConversionRecipe:
    """``recipe`` with ``PLAIN``'s value of every precision lever (its other fields kept)."""
    return recipe.replace(**{name: getattr(PLAIN, name) for name in LEVERS})


STAGES = {
    "calibrate": ("calibration_seeds",),
    "saturate": ("obs_limit", "input_gain", "max_input_gain"),
    "scale": (
        "rescale",
        "neuron_scales",
        "neuron_margin",
        "search_scales",
        "state_target",
        "message_target",
        "sigma_delta",
    ),
    "export": (
        "threshold",
        "layer_thresholds",
        "input_threshold",
        "steps_per_control",
        "ramp_steps",
        "preroll",
        "dither",
        "dither_signs",
    ),
    "trim": ("output_trim",),
    "report": (),
}
"""The stages in the order they run, and the recipe fields each reads."""


def convert(
    actor: nn.Module,
    out: str | Path,
    recipe: ConversionRecipe = DEFAULT,
    calibration: np.ndarray | None = None,
    *,
    source_sha256: str = "",
    source_path: str = "",
) -> Path:
    """Convert a torch ReLU MLP ``actor`` into the netx file ``out`` by ``recipe``; returns ``out``.

    Args:
        actor: ``nn.Sequential`` of Linear and ReLU layers (any depth and widths), e.g. the shipped actor.
        out: the file to write, in an existing folder; not a link, nor in the package's data (the shipped
            files). Written whole or not at all: a failed conversion leaves what was there.
        recipe: the conversion (``DEFAULT`` unless given).
        calibration: (n, obs_dim) observations the actor sees (one sequence), or (episodes, steps, obs_dim)
            equally long episodes, whose boundaries no per-step change is counted across. None: recorded by
            flying ``recipe.calibration_seeds`` Astrobee episodes (a 12 -> 6 actor only).
        source_sha256, source_path: provenance recorded in the file.

    Raises:
        NetxError: not a ReLU MLP, bad recipe or calibration, weights that saturate without rescaling, or a
            layer the thresholds silence on the calibration observations.
        OutputPathError: ``out`` cannot be written (see above).
    """
    from neuroflyer.atomic import atomic_path
    from neuroflyer.netx.convert import convert_actor
    from neuroflyer.paths import HDF5, check_destination

    out = check_destination(out, "out", HDF5)  # before any work: not the package's data, no link, a folder
    if calibration is None:
        calibration = calibrate(actor, recipe)
    with atomic_path(out) as tmp:  # a failed conversion leaves the file that was there
        convert_actor(actor, calibration, tmp, recipe, source_sha256, source_path)
    return out


def calibrate(actor: nn.Module, recipe: ConversionRecipe = DEFAULT) -> np.ndarray:
    """The calibrate stage without observations of one's own: (episodes, steps, 12) observations of the
    float actor flying Astrobee, the undock and ``recipe.calibration_seeds`` random goals."""
    from neuroflyer.netx.calibration import CALIBRATION_SEED0, record_episodes

    return record_episodes(actor, range(CALIBRATION_SEED0, CALIBRATION_SEED0 + recipe.calibration_seeds))
