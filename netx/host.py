"""The host codec: every host-side setting around a netx SDNN, and the one encoding and decoding of its I/O.

The chip runs the network; the host turns float observations into the input layer's integers and the output
layer's integers back into actions. Per Lava step t = 1, 2, ... of an episode (K = ``steps_per_control``,
R = ``ramp_steps``, P: R when pre-rolled, else 0; the clock of K and P is ``ControlClock``, ``codec.clock``)::

    c = max(t - 1 - P, 0) // K                  # the control step t belongs to (the pre-roll's are step 0)
    x = obs + dither * (-1)**c * dither_signs   # the dither, flipping every control step
    x = clip(x, +-obs_limit)                    # the host's saturation, before the gain (0: none)
    q = rint(input_gain * s * x * min(1, t / R) * 2**6)   # s: input_scales (1 each if empty)
    q = clip(q, +-INPUT_INT_LIMIT)              # 2047: (q << 12) stays inside the 24-bit state

and after each control step's last Lava step (P + K (c + 1)), from the final Sigma's output y_int = y * 2**18::

    a = head(y / output_scale + output_bias)    # head: identity, or tanh for an actor ending in nn.Tanh
    a = clip(a, action_low, action_high)        # only where clip_actions (Astrobee's [-1, 1])

Saturated entries are counted at both clips (``encode`` returns the count). On Loihi 2 the host also runs the
Input block's Delta encoding (``delta_encode``), with messages saturated at ``message_bits``.

The start-up ramp spreads the first observation over R Lava steps, so the first message from the zero state is
1/R of it and the scales are bounded by the 24-bit states rather than by that one step. Pre-rolled, those R
steps come before the first control step, whose action then answers the whole first observation; the robot
waits at rest meanwhile. The dither keeps the neurons near their thresholds sending where the observation
changes by less than a threshold, so the output follows it on average (``netx.dither``). All of it is host
arithmetic: the chip runs the network it always runs.

Stored as the subgroup ``neuroflyer/host`` of the netx file, its attributes the fields plus ``schema_version``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.attrs import Bound, as_floats, scalar, shown
from neuroflyer.netx.errors import NetxError
from neuroflyer.numbers import is_int, is_number  # noqa: F401  (the codec's users import them from here)

SCHEMA_VERSION = 1
"""Version of the ``host`` subgroup's layout; a file with another is refused."""

_ARRAYS = ("output_scale", "output_bias", "dither_signs", "action_low", "action_high", "input_scales")

HEADS = ("", "tanh")
"""The squashing heads ``decode`` may apply after the output scale and bias ("": none)."""

MAX_STEPS_PER_CONTROL = 64
"""The largest K a file may ask for: a 200-step episode is then 12 800 Lava steps, minutes on ``lava-cpu``."""
MAX_INPUT_GAIN = float(fp.INPUT_INT_LIMIT)
"""The largest input gain: above it the 12-bit input saturates at |obs| < 1/64."""
MAX_DITHER = 1.0
"""The largest dither, in observation units (entries of order 1; more drowns the observation)."""
MAX_OBS_LIMIT = 1e6
"""The largest host saturation point, in observation units (beyond it, it never acts)."""


MAX_RAMP_CONTROL_STEPS = 200
"""The longest start-up ramp, in control steps (an Astrobee episode's length)."""


def max_ramp_steps(steps_per_control: int, episode_length: int | None = None) -> int:
    """The longest start-up ramp, in Lava steps: K * ``episode_length`` (default ``MAX_RAMP_CONTROL_STEPS``)."""
    if episode_length is None:
        episode_length = MAX_RAMP_CONTROL_STEPS
    return int(steps_per_control) * int(episode_length)


@dataclass(frozen=True)
class ControlClock:
    """The one control-step clock: K Lava steps per control step, after P pre-roll steps.

    Lava steps t = 1, 2, ... of an episode, control steps c = 0, 1, ...::

        c(t)       = max(t - 1 - P, 0) // K     # the control step whose observation step t feeds
        read(c)    = P + K (c + 1)              # the Lava step whose output is control step c's action
        steps(n)   = P + K n                    # Lava steps of an episode of n control steps

    The host codec (``HostCodec.clock``), the emulator, the Lava processes, the closed loop and the fine-tuning
    model all ask it; nothing else works these out.
    """

    steps_per_control: int = 4
    """K, Lava steps per control step (>= 1); the observation is held for all of them, the last one's output
    read."""
    preroll_steps: int = 0
    """P, Lava steps before the first control step's K (the start-up ramp's, pre-rolled); 0: none."""

    def __post_init__(self) -> None:
        k, p = self.steps_per_control, self.preroll_steps
        if not (is_int(k) and k >= 1 and is_int(p) and p >= 0):
            raise NetxError(f"a control clock needs K >= 1 and a pre-roll >= 0 (integers), got K={k}, P={p}")
        object.__setattr__(self, "steps_per_control", int(k))
        object.__setattr__(self, "preroll_steps", int(p))

    def episode_steps(self, control_steps: int) -> int:
        """Lava steps of an episode of ``control_steps`` control steps: P + K * control_steps."""
        return self.preroll_steps + self.steps_per_control * int(control_steps)

    def steps_of_control(self, first: bool) -> int:
        """Lava steps of one control step: K, and P more for an episode's first."""
        return self.steps_per_control + (self.preroll_steps if first else 0)

    def read_step(self, control_step: int) -> int:
        """The 1-based Lava step whose output is 0-based control step ``control_step``'s action."""
        return self.preroll_steps + self.steps_per_control * (int(control_step) + 1)

    def readout(self) -> slice:
        """The 0-based Lava steps whose output is a control step's action, as a slice of an episode's steps."""
        return slice(self.preroll_steps + self.steps_per_control - 1, None, self.steps_per_control)

    def is_readout(self, t: int) -> bool:
        """Whether 1-based Lava step ``t`` is a control step's last, the one whose output is applied."""
        t = int(t) - self.preroll_steps
        return t > 0 and t % self.steps_per_control == 0

    def control_step(self, t: int | np.ndarray) -> int | np.ndarray:
        """The 0-based control step of 1-based Lava step(s) ``t`` (an int for an int: the quantize process asks
        every Lava step)."""
        if isinstance(t, int | np.integer):
            return max(int(t) - 1 - self.preroll_steps, 0) // self.steps_per_control
        return np.maximum(np.asarray(t) - 1 - self.preroll_steps, 0) // self.steps_per_control

    def delay(self, depth: int) -> int:
        """Control steps between the observation an action answers and the control step it is read in, for an
        output ``depth`` Lava steps behind its input (a Dense delays by one): ceil((depth + 1 - K) / K), >= 0.
        The observation of control step c is fed from Lava step P + cK + 1, the action read at P + (c + 1) K."""
        return max(-((self.steps_per_control - int(depth) - 1) // self.steps_per_control), 0)

    def hold(self, per_control: np.ndarray, axis: int = 0) -> np.ndarray:
        """Values per control step along ``axis`` -> per Lava step, as the host feeds them: each held K steps,
        the first's P more before them (length P + K * n)."""
        held = np.repeat(np.asarray(per_control), self.steps_per_control, axis=axis)
        first = np.take(held, [0] * self.preroll_steps, axis=axis)
        return np.concatenate([first, held], axis=axis)


@dataclass(frozen=True, eq=False)
class HostCodec:
    """What the host does around the network (equations in the module docstring)."""

    input_gain: float
    """c: the network sees c * obs (folded out of the first Dense's weights)."""
    output_scale: np.ndarray
    """Per-action factor the output layer was multiplied by; ``decode`` divides by it."""
    output_bias: np.ndarray
    """Per-action bias added on the host (netx's Sigma carries none)."""
    obs_limit: float = 0.0
    """|obs| is saturated here before the gain; 0: only at the input neuron's own 12-bit point
    (``fixed_point.saturation_point``)."""
    dither: float = 0.0
    """Amplitude of the dither, in scaled observation units; 0: none."""
    dither_signs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Per observation entry, the dither's sign (0: undithered); empty: no dither."""
    ramp_steps: int = 0
    """R, the start-up ramp's length in Lava steps; 0: the observation whole from the first step."""
    preroll: bool = False
    """The ramp's R steps come before the first control step rather than inside it."""
    steps_per_control: int = 4
    """K, Lava steps per control step; the observation is held for all of them, the last one's output read."""
    message_bits: int = fp.MESSAGE_BITS
    """Width of the graded spikes the host's Delta encoder sends (Loihi 2's 16 bit)."""
    head: str = ""
    """The squashing head applied after the output bias (``HEADS``: "" none, "tanh")."""
    clip_actions: bool = True
    """Clip actions to [``action_low``, ``action_high``] after the head (where the action space asks it)."""
    action_low: np.ndarray = field(default_factory=lambda: np.full(1, -1.0))
    """Per action (or one for all), the clip's low end; without the clip, the actor's range on its calibration."""
    action_high: np.ndarray = field(default_factory=lambda: np.full(1, 1.0))
    """Per action (or one for all), the clip's high end."""
    input_scales: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Per observation entry, a factor s_j >= 1 on the gain: the network sees c * s_j * obs_j (folded out of
    the first Dense's columns); empty: 1 for every entry."""

    def __post_init__(self) -> None:
        for name in _ARRAYS:
            object.__setattr__(self, name, np.atleast_1d(np.asarray(getattr(self, name), dtype=np.float64)))

    @cached_property
    def clock(self) -> ControlClock:
        """The control-step clock of these settings: K = ``steps_per_control``, P = ``ramp_steps`` where
        pre-rolled, else 0 (``NetxError`` for settings no clock has; ``check`` says more)."""
        return ControlClock(
            scalar(self.steps_per_control), scalar(self.ramp_steps) if scalar(self.preroll) else 0
        )

    def ramp(self, t: int | np.ndarray) -> float | np.ndarray:
        """min(1, t / R) at 1-based Lava step(s) ``t`` (1 everywhere without a ramp)."""
        if not np.ndim(t):
            return min(1.0, float(t) / float(self.ramp_steps)) if self.ramp_steps > 0 else 1.0
        if self.ramp_steps <= 0:
            return np.ones_like(np.asarray(t, dtype=np.float64))
        return np.minimum(1.0, np.asarray(t, dtype=np.float64) / float(self.ramp_steps))

    def dither_offset(self, control_step: int | np.ndarray) -> np.ndarray | float:
        """dither * (-1)**c * dither_signs at 0-based control step(s) c, shape (..., n); 0 without a dither."""
        if not self.dither or not self.dither_signs.size:
            return 0.0
        flip = 1.0 - 2.0 * (np.asarray(control_step) % 2)
        return float(self.dither) * np.asarray(flip, dtype=np.float64)[..., None] * self.dither_signs

    def encode_key(self, t: int) -> tuple[int, float]:
        """What ``encode`` reads of a 1-based Lava step ``t`` besides the observation: the dither's sign
        (-1)**c (0 without a dither) and the ramp factor. Two steps with equal keys encode one observation alike,
        so an encoding may be reused while the observation is held (the quantize process does)."""
        dithered = bool(self.dither) and bool(self.dither_signs.size)
        return (1 - 2 * (self.clock.control_step(int(t)) % 2)) if dithered else 0, self.ramp(int(t))

    def encode(self, obs: np.ndarray, t: int | np.ndarray) -> tuple[np.ndarray, int]:
        """Float observations (..., n) at 1-based Lava step(s) ``t`` -> (int32 a_in integers, entries saturated).

        ``t`` is a number, or an array of the shape of obs without its last axis (one step per row).
        """
        x = np.asarray(obs, dtype=np.float64)
        if self.dither:
            x = x + self.dither_offset(self.clock.control_step(t))
        ramp = self.ramp(t)
        return self.quantize(x, ramp[..., None] if np.ndim(ramp) else ramp)

    def quantize(self, x: np.ndarray, ramp: float | np.ndarray = 1.0) -> tuple[np.ndarray, int]:
        """The saturation, ramp factor ``ramp``, gain and rounding of ``encode``, without the dither."""
        gain, limit = float(self.input_gain), float(self.obs_limit)
        x = np.asarray(x, dtype=np.float64)
        clipped = None
        # np.minimum/maximum give np.clip's values at a fraction of its call overhead, and a ramp of exactly 1
        # is left out (x * 1.0 is x): this runs once per control step of every robot's act.
        if limit and limit < fp.saturation_point(gain):
            clipped = np.abs(x) > limit
            x = np.minimum(np.maximum(x, -limit), limit)
        if self.input_scales.size:
            gain = gain * self.input_scales
        scaled = x * ramp if np.ndim(ramp) or ramp != 1.0 else x
        scaled = np.rint(scaled * (gain * (1 << fp.INPUT_EXP)))
        over = np.abs(scaled) > fp.INPUT_INT_LIMIT
        n_saturated = int(np.count_nonzero(over if clipped is None else clipped | over))
        np.maximum(scaled, -fp.INPUT_INT_LIMIT, out=scaled)
        return np.minimum(scaled, fp.INPUT_INT_LIMIT, out=scaled).astype(np.int32), n_saturated

    def delta_encode(self, q: np.ndarray, act: np.ndarray, residue: np.ndarray, vth: int):
        """The Input block's Delta neuron on the host (``fixed_point.delta_encode``) at ``message_bits``."""
        return fp.delta_encode(q, act, residue, vth, message_bits=int(self.message_bits))

    def action(self, y: np.ndarray) -> np.ndarray:
        """Float outputs y (..., n_out) -> actions finish(y / output_scale + output_bias)."""
        return self.finish(y / self.output_scale + self.output_bias)

    def finish(self, a: np.ndarray) -> np.ndarray:
        """The head, then the clip (where asked), of pre-head actions ``a`` (..., n_out)."""
        if self.head == "tanh":
            a = np.tanh(a)
        if not self.clip_actions:
            return a
        return np.minimum(np.maximum(a, self.action_low), self.action_high)  # np.clip's values, faster

    def decode(self, y_int: np.ndarray) -> np.ndarray:
        """The final Sigma's output integers (y * 2**18) -> actions (``action``)."""
        return self.action(fp.output_to_float(y_int))

    def replace(self, **changes) -> HostCodec:
        """A copy with ``changes`` applied (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def check(self, obs_dim: int, action_dim: int, where: str = "host codec") -> None:
        """Raise ``NetxError`` unless every setting is usable for ``obs_dim`` observation entries and
        ``action_dim`` actions: each scalar within ``BOUNDS`` (``check_setting``: K <= ``MAX_STEPS_PER_CONTROL``,
        a ramp no longer than an episode, ...), positive output scales, the dither's signs in [-1, 1]."""
        for name in BOUNDS:
            check_setting(name, getattr(self, name), where, self.steps_per_control)
        as_floats(self.output_scale, where, "output_scale", low=np.finfo(float).tiny, sizes=(action_dim,))
        as_floats(self.output_bias, where, "output_bias", sizes=(action_dim,))
        as_floats(self.dither_signs, where, "dither_signs", -1.0, 1.0, sizes=(0, obs_dim))
        scales = as_floats(self.input_scales, where, "input_scales", 1.0, sizes=(0, obs_dim))
        if scales.size and float(self.input_gain) * scales.max() > MAX_INPUT_GAIN:
            raise NetxError(f"{where}: input_gain * input_scales must stay within {MAX_INPUT_GAIN:g}")
        low = as_floats(self.action_low, where, "action_low", sizes=(1, action_dim))
        high = as_floats(self.action_high, where, "action_high", sizes=(1, action_dim))
        if self.clip_actions and not (low < high).all():
            raise NetxError(f"{where}: action_low must lie below action_high, got {low} and {high}")
        if self.head not in HEADS:
            raise NetxError(f"{where}: head must be one of {HEADS}, got {shown(self.head)}")

    def to_attrs(self) -> dict:
        """The fields as HDF5 attributes, with ``schema_version``."""
        out = {"schema_version": SCHEMA_VERSION}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = np.asarray(value, dtype=np.float64) if f.name in _ARRAYS else value
        return out

    @classmethod
    def from_attrs(cls, attrs: dict, where: str) -> HostCodec:
        """The codec of a ``host`` subgroup's attributes; ``NetxError`` naming ``where`` and the field for an
        unknown schema version, an unknown attribute or a missing one."""
        attrs = dict(attrs)
        version = scalar(attrs.pop("schema_version", -1))
        if type(version) is not int or version != SCHEMA_VERSION:
            raise NetxError(
                f"{where}: host schema_version {shown(version)}, this code reads {SCHEMA_VERSION}"
            )
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(attrs) - set(names))
        if unknown:
            raise NetxError(f"{where}: unknown host attribute {unknown[0]!r} (written by newer code?)")
        missing = [
            n
            for n, f in names.items()
            if n not in attrs
            and f.default is dataclasses.MISSING
            and f.default_factory is dataclasses.MISSING
        ]
        if missing:
            raise NetxError(f"{where}: host settings lack {missing[0]!r}")
        values = {k: as_floats(attrs[k], where, k) for k in _ARRAYS if k in attrs}
        k = check_setting("steps_per_control", attrs.get("steps_per_control", cls.steps_per_control), where)
        # K first: it bounds the ramp, checked before anything allocates or runs an episode of it.
        values.update({n: check_setting(n, attrs[n], where, k) for n in BOUNDS if n in attrs})
        return cls(**values)


BOUNDS = {
    "input_gain": Bound(float, 0.0, MAX_INPUT_GAIN, above_low=True),
    "obs_limit": Bound(float, 0.0, MAX_OBS_LIMIT),
    "dither": Bound(float, 0.0, MAX_DITHER),
    "preroll": Bound(bool),
    "clip_actions": Bound(bool),
    "head": Bound(str),
    "steps_per_control": Bound(int, 1, MAX_STEPS_PER_CONTROL),
    "ramp_steps": Bound(int, 0),
    "message_bits": Bound(int, 1, fp.STATE_BITS),
}
"""The one table of each scalar host setting's kind and bounds: the codec (``check``), the file reader
(``from_attrs``) and the conversion recipe (``ConversionRecipe.check``) read values through it
(``check_setting``). The ramp's upper end is an episode's Lava steps at K (``max_ramp_steps``)."""


def check_setting(name: str, value, where: str, steps_per_control=None):
    """``value`` as host setting ``name``'s kind within ``BOUNDS`` (the ramp's bounded by K =
    ``steps_per_control``, default the codec's), or ``NetxError`` naming ``where`` and the field."""
    bound = BOUNDS[name]
    if name != "ramp_steps":
        return bound.read(value, where, name)
    k = BOUNDS["steps_per_control"].read(
        HostCodec.steps_per_control if steps_per_control is None else steps_per_control,
        where,
        "steps_per_control",
    )
    return bound.read(value, where, name, high=max_ramp_steps(k))
