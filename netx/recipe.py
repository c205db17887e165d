"""The one conversion recipe, as plain data: every choice the conversion (``netx.convert``) makes, by stage.

::

    calibrate   the observations the actor sees, split into fit and check episodes (``check_fraction``)
    saturate    the host's |obs| limit and the input gain c (fitted, fixed, the limit's own, or calibrated)
    scale       ReLU-homogeneous rescaling: one scale per hidden neuron (or per layer), within 8-bit weights,
                24-bit states and 16-bit messages on the fit observations, shrunk until the check ones fit too;
                each hidden bias then corrected for the mean offset its layer's 8-bit weights make
    threshold   the hidden thresholds: given, or the sparsest whose own open-loop error on the check episodes
                (against the same network with no dead band) is within ``action_error`` (``threshold = AUTO``),
                optionally judged again by a rollout's score (``score_episodes``, ``netx.threshold_score``)
    export      the host codec (ramp, pre-roll, K, dither, head, clip) and lava-dl's blocks into ``layer/``
    trim        the host's output bias, so the SDNN's steady action at obs = 0 is the ANN's (``models.trim``),
                or its mean action over the fit episodes (``bias_correction``)
    finetune    distil the ANN's actions into the 8-bit network on the states the SDNN visits, on the chip's
                arithmetic (``netx.finetune.distil``; ``finetune_rounds``, 0: off); the best round by the check
                episodes' error is kept, the unfine-tuned file among the candidates (a clean round before it
                where it breaks a limit in its flights)
    report      the open-loop report on the fit observations and on the check episodes; a layer that never
                sends is refused, and so is a limit violated on the check episodes unless ``allow_violations``

``ConversionRecipe()`` is ``DEFAULT``: it fits the actor it is given from its calibration observations alone.
``ASTROBEE`` is the recipe tuned by flying the shipped Astrobee policy, which the Astrobee commands use
(``export``, ``finetune``, ``sweep``, ``study``); ``PLAIN`` is ``ASTROBEE`` without its precision levers. A
command-line flag only replaces a field (``dataclasses.replace``).

Importing this module imports neither torch nor lava: a recipe is data, and the pipeline lives elsewhere.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.dither import DITHER_SIGNS
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import check_setting
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, check_model

AUTO = "auto"
"""The value of ``obs_limit``, ``input_gain`` or ``threshold`` that the conversion fits to the actor."""

HEADS = ("", "tanh")
"""The squashing heads an actor may end in (``nn.Tanh``), applied by the host after decoding."""


@dataclass(frozen=True)
class ConversionRecipe:
    """Every choice of the conversion, by stage (defaults: ``DEFAULT``, the one that fits any actor)."""

    # calibrate
    calibration_seeds: int = 400
    """Random-goal episodes the Astrobee commands fly with the float actor when no calibration observations
    are given (``neuroflyer.apps.calibration``; with 100 the states of unseen goals rose 1.26x above the
    calibrated peak, with 400 1.15x). The conversion itself always takes observations."""
    check_fraction: float = 0.25
    """Fraction of the calibration episodes held out as check episodes (at least one; a single sequence is
    split in time): the limits and the error budget are judged on them. 0: none, everything fits."""
    # saturate
    obs_limit: float | str | None = AUTO
    """The host saturates |obs| here before the gain, and the scales are calibrated on what it then feeds;
    ``AUTO``: ``obs_headroom`` times the largest |obs| of the fit episodes; None: no saturation beyond the
    input neuron's own 12-bit point."""
    obs_headroom: float = 1.25
    """With ``AUTO`` limits and gain: the margin over the fit episodes' largest |obs| and per-step change."""
    input_gain: float | str | None = AUTO
    """Input gain c. ``AUTO``: the largest whose 12-bit point is the limit and whose largest per-step input
    change (fit episodes, times ``obs_headroom``) stays within ``message_target``; a number: fixed; None: the
    gain whose own 12-bit point is ``obs_limit``, or without a limit the calibrated one (at most
    ``max_input_gain``)."""
    entry_gains: float = 64.0
    """With an ``AUTO`` gain: the largest factor s_j by which observation entry j's own gain may exceed the
    common one (``netx.fit.entry_scales``: its own largest per-step change within ``message_target``, its
    12-bit point kept at the common limit), so a slow entry is not quantized at the step of the one that
    changes fastest; 1: one gain for every entry."""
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
    balance_scales: bool = True
    """With per-neuron scales: shrink hidden layers' scales where that lets the next layer's 8-bit weights
    round the float network more finely (``netx.fit.balance``)."""
    layer_bias_correction: bool = True
    """Set each hidden layer's bias so its neurons' mean input over the fit observations, with the 8-bit weights
    of it and of the layers before it, is the float network's (``netx.layer_bias``); the output's offset is
    ``bias_correction``'s."""
    search_scales: bool = True
    """With per-layer scales: search them for the smallest quantized error (False: the largest allowed)."""
    state_target: float = 24.0
    """Largest |state| on the fit observations (the 24-bit limit is 32: unseen episodes may reach a third
    more)."""
    message_target: float = 5.0
    """Largest per-step change on the fit observations (the 16-bit limit is 8: unseen episodes may reach 1.6
    times more); inf ignores the width (simulation only)."""
    refits: int = 4
    """Times the scale stage may shrink its targets (by ``refit_shrink``) while the check episodes violate a
    limit (with check episodes and an ``AUTO`` gain only)."""
    check_margin: float = 0.9
    """A refit follows while a message or state on the check episodes exceeds this fraction of its limit; a
    fine-tuned round is kept only within it, on the check episodes and on its flights."""
    refit_shrink: float = 0.8
    """Factor on the state and message targets (and the fitted gain) per refit."""
    sigma_delta: str = DEFAULT_MODEL
    """SigmaDelta model the scale search emulates and the trim and report are measured with."""
    # threshold
    threshold: float | str = AUTO
    """Delta threshold of the hidden layers in activation units (slayer floors it to 1/64: 0.1 -> 6/64);
    ``AUTO``: per layer, the sparsest whose added open-loop error is within ``action_error``."""
    layer_thresholds: tuple[float, ...] | None = None
    """Threshold of each hidden layer; None gives every hidden layer ``threshold``."""
    action_error: float = 0.02
    """The error budget of an ``AUTO`` threshold: the largest 99th percentile of |SDNN - the same SDNN with
    no dead band| accepted on the check episodes, open loop, in action units (after the head): what the
    thresholds add to the error the 8-bit weights already make (the report states both)."""
    score_episodes: int = 0
    """Where ``convert`` is given a rollout with a score: episodes each threshold candidate flies, the sparsest
    within ``score_slack`` of the best score kept (``netx.threshold_score``); 0: the open-loop budget alone."""
    score_slack: float = 0.02
    """Fraction of the best candidate's |score| a sparser candidate may lose and still be kept."""
    input_threshold: float | None = 0.0
    """Threshold of the input Delta layer in units of c * obs (0: every change is sent); None: ``threshold``."""
    # export
    steps_per_control: int = 4
    """K, Lava steps per control step with the observation held (at least the Dense delays + 1)."""
    ramp_steps: int = 8
    """R, the host's start-up ramp in Lava steps (``netx.host``); 0: none."""
    preroll: bool = True
    """The ramp comes before the episode's first control step, not inside it."""
    dither: float | None = 0.0
    """Amplitude of the host's dither; None: ``netx.dither.default_dither`` of the hidden thresholds'
    mantissas (0.0035 at 6/64); 0: none."""
    dither_signs: tuple[float, ...] | None = None
    """Per observation entry, the dither's sign (the preset's choice, one per observation entry); None: no
    dither."""
    action_clip: tuple[float, float] | None = None
    """The host clips actions (after the head) to [low, high]; None: no clip (the actor's own range)."""
    # trim
    output_trim: bool = False
    """Set the host's output bias so the SDNN's steady action at obs = 0 is the ANN's."""
    bias_correction: bool = True
    """Without ``output_trim``: set the host's output bias so the SDNN's mean pre-head action over the fit
    episodes, flown open loop, is the ANN's (post-training quantization's bias correction: the rounding of every
    weight leaves a mean offset in each action, which the host, adding the bias anyway, removes for free)."""
    # finetune
    finetune_rounds: int = 0
    """DAgger rounds of the fine-tuning stage (``netx.finetune.distil``): each flies the current network
    through ``convert``'s ``rollout`` (without one, trains on the fit episodes alone), labels the states with
    the ANN and trains on every round's; 0: no fine-tuning."""
    finetune_episodes: int = 4
    """Episodes the rollout flies per round."""
    finetune_epochs: int = 4
    """Passes over the aggregated episodes per round."""
    finetune_batch: int = 2
    """Episodes per gradient step."""
    finetune_lr: float = 1e-3
    """Adam learning rate of the weights, hidden biases and output bias (float units of the scaled network;
    one 8-bit weight step is 1/32)."""
    finetune_check_episodes: int = 8
    """Episodes each fine-tuned round also flies, never trained on, before it may be kept (a Gymnasium rollout:
    seeds ``FINETUNE_CHECK_SEED0`` on; a callable: one more call with that many robots); 0: its own flights
    alone judge it."""
    finetune_margin: float = 0.5
    """Fraction of the 16-bit message and 24-bit state limits beyond which the distillation loss penalises a
    hidden sigma (either sign), act, message or output sigma (``train.limit_penalty``)."""
    finetune_penalty: float = 1.0
    """Weight of that limit penalty in the distillation loss (0: none)."""
    finetune_refit: bool = True
    """Before each round's training, shrink each hidden neuron (ReLU homogeneity) until its |sigma| and
    messages on the episodes trained on are within ``finetune_margin`` of the limits
    (``netx.finetune.refit``)."""
    # report
    allow_violations: bool = False
    """Convert even where the check episodes reach beyond 16-bit messages or 24-bit states; the violations
    then reach the caller as ``warnings`` and in the report. False: such a conversion is refused."""

    def replace(self, **changes) -> ConversionRecipe:
        """This recipe with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    @property
    def fits_thresholds(self) -> bool:
        """The thresholds come from the error budget (``threshold = AUTO`` and no per-layer ones)."""
        return self.threshold == AUTO and self.layer_thresholds is None

    def hidden_thresholds(self, n_hidden: int) -> tuple[float, ...]:
        """The threshold of each of ``n_hidden`` hidden layers (an ``AUTO`` threshold starts at 0)."""
        if self.layer_thresholds is None:
            return (0.0 if self.threshold == AUTO else float(self.threshold),) * n_hidden
        if len(self.layer_thresholds) != n_hidden:
            raise NetxError(
                f"layer thresholds need one per hidden layer ({n_hidden}), got {self.layer_thresholds}"
            )
        return tuple(float(t) for t in self.layer_thresholds)

    def check(self) -> None:
        """Raise ``NetxError`` for a recipe no conversion can use (before any work starts)."""
        if self.threshold != AUTO:
            fp.threshold_mant(self.threshold, "threshold")
        for t in self.layer_thresholds or ():
            fp.threshold_mant(t, "layer threshold")
        if self.input_threshold is not None:
            fp.threshold_mant(self.input_threshold, "input threshold")
        if self.input_threshold is None and self.threshold == AUTO:
            raise NetxError("an automatic threshold needs a numeric input threshold (0: every change sent)")
        ints = (("calibration_seeds", 1), ("refits", 0), ("finetune_rounds", 0))  # K, ramp: the codec's table
        ints += (("finetune_episodes", 1), ("finetune_epochs", 1), ("finetune_batch", 1))
        ints += (("finetune_check_episodes", 0), ("score_episodes", 0))
        for name, low in ints:
            value = getattr(self, name)
            if not _is_int(value) or value < low:
                raise NetxError(f"{name.replace('_', ' ')} must be an integer >= {low}, got {value!r}")
        for name in ("obs_limit", "input_gain"):
            value = getattr(self, name)
            if value != AUTO and value is not None and not (_is_number(value) and value > 0):
                raise NetxError(
                    f"{name.replace('_', ' ')} must be a positive number, {AUTO!r} or None, got {value!r}"
                )
        if not (_is_number(self.entry_gains) and self.entry_gains >= 1):
            raise NetxError(f"entry gains must be a number >= 1, got {self.entry_gains!r}")
        positive = ("max_input_gain", "neuron_margin", "state_target", "action_error", "obs_headroom")
        for name in (*positive, "finetune_lr"):
            value = getattr(self, name)
            if not (_is_number(value) and value > 0):
                raise NetxError(f"{name.replace('_', ' ')} must be a positive number, got {value!r}")
        for name in ("check_margin", "finetune_margin"):
            value = getattr(self, name)
            if not (_is_number(value) and 0 < value <= 1):
                raise NetxError(f"{name.replace('_', ' ')} must be a number in (0, 1], got {value!r}")
        if self.score_episodes and not self.fits_thresholds:
            raise NetxError("score episodes judge automatic thresholds only; the recipe's threshold is fixed")
        if not (_is_number(self.finetune_penalty) and self.finetune_penalty >= 0):
            raise NetxError(f"finetune penalty must be a number >= 0, got {self.finetune_penalty!r}")
        for name in ("finetune_refit", "bias_correction", "layer_bias_correction"):
            if not isinstance(getattr(self, name), bool):
                raise NetxError(
                    f"{name.replace('_', ' ')} must be True or False, got {getattr(self, name)!r}"
                )
        for name in ("check_fraction", "refit_shrink", "score_slack"):
            value = getattr(self, name)
            if not (_is_number(value) and 0 <= value < 1):
                raise NetxError(f"{name.replace('_', ' ')} must be a number in [0, 1), got {value!r}")
        # The fields the host codec bounds, against its own table (netx.host.BOUNDS).
        for name in ("steps_per_control", "ramp_steps", "preroll", "dither", "input_gain"):
            value = getattr(self, name)
            if value is not None and value != AUTO:
                check_setting(name, value, "recipe", self.steps_per_control)
        if self.dither_signs is not None and not all(
            _is_number(s) and -1 <= s <= 1 for s in self.dither_signs
        ):
            raise NetxError(f"dither signs must be numbers in [-1, 1], got {self.dither_signs!r}")
        if self.action_clip is not None:
            clip = tuple(self.action_clip)
            if len(clip) != 2 or not all(_is_number(v) for v in clip) or not clip[0] < clip[1]:
                raise NetxError(f"action clip must be (low, high) with low < high, got {self.action_clip!r}")
        if self.state_target > fp.STATE_LIMIT:
            raise NetxError(f"state target must be in (0, {fp.STATE_LIMIT:g}], got {self.state_target}")
        if isinstance(self.message_target, bool) or not (
            isinstance(self.message_target, numbers.Real) and self.message_target > 0
        ):
            raise NetxError(
                f"message target must be > 0, got {self.message_target!r}"
            )  # inf: simulation only
        if not self.search_scales and self.neuron_scales and self.rescale:
            raise NetxError("greedy scales choose one scale per layer: use them without per-neuron scales")
        check_model(self.sigma_delta)


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


DEFAULT = ConversionRecipe()
"""The conversion that fits the actor it is given: gain, saturation, scales and thresholds from its
calibration observations, limits and error budget judged on held-out check episodes."""

ASTROBEE = ConversionRecipe(
    check_fraction=0.0,
    entry_gains=1.0,
    balance_scales=False,
    message_target=7.5,
    state_target=30.0,
    obs_limit=None,
    input_gain=None,
    threshold=0.05,
    dither=None,
    dither_signs=tuple(DITHER_SIGNS.tolist()),
    action_clip=(-1.0, 1.0),
    output_trim=True,
    bias_correction=False,
    layer_bias_correction=False,
    allow_violations=True,
)
"""The recipe tuned for the shipped Astrobee policy, each value chosen by flying closed loop on goals used
neither in calibration nor in evaluation (``models/policies/README.md``); it reproduces the shipped file."""

PLAIN = ASTROBEE.replace(
    neuron_scales=False,
    state_target=24.0,
    input_threshold=None,
    ramp_steps=0,
    preroll=False,
    dither=0.0,
    output_trim=False,
)
"""``ASTROBEE`` without the precision levers: one scale per layer, states to 24, input threshold = hidden,
no ramp, dither or trim."""

LEVERS = tuple(
    f.name for f in dataclasses.fields(PLAIN) if getattr(PLAIN, f.name) != getattr(ASTROBEE, f.name)
)
"""The fields ``PLAIN`` sets apart from ``ASTROBEE``: the precision levers."""

PRESETS = {"default": DEFAULT, "astrobee": ASTROBEE, "plain": PLAIN}
"""The recipes by name (``convert(recipe="astrobee")``)."""


def without_levers(recipe: ConversionRecipe) -> ConversionRecipe:
    """``recipe`` with ``PLAIN``'s value of every precision lever (its other fields kept)."""
    return recipe.replace(**{name: getattr(PLAIN, name) for name in LEVERS})


def as_recipe(recipe) -> ConversionRecipe:
    """A ``ConversionRecipe``, or a preset's name (``PRESETS``), as a checked recipe; ``NetxError`` else."""
    if isinstance(recipe, str) and recipe.lower() in PRESETS:
        recipe = PRESETS[recipe.lower()]
    if not isinstance(recipe, ConversionRecipe):
        raise NetxError(
            f"recipe must be a ConversionRecipe or one of {', '.join(map(repr, PRESETS))}, got {recipe!r}"
        )
    recipe.check()
    return recipe
