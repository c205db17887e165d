"""Bounds on every numeric option: one ``argparse`` type that refuses what the code cannot run.

``number(kind, low, high, why)`` is the ``type=`` of each numeric option; a value outside [low, high], NaN,
inf or a non-number ends the command before anything runs, in argparse's one line with exit status 2, and the
line states the bound and where it comes from. ``numbers(...)`` is the same for a comma-separated list.
``bound_plain_numbers(parser)`` gives options still typed ``int``/``float`` (those of shared argument groups)
their bound from ``BY_DEST``, or the finite-number bound ``ANY_FLOAT``/``ANY_INT``.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from neuroflyer.envs.seeds import SEED_MAX
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.host import (
    MAX_DITHER,
    MAX_INPUT_GAIN,
    MAX_OBS_LIMIT,
    MAX_STEPS_PER_CONTROL,
    max_ramp_steps,
)
from neuroflyer.train.limits import BYTES_PER_ROBOT, max_num_envs

EPISODES_MAX = 100_000
"""Episodes of one command (per backend and task): about a day of emulator flights at a second each."""
ITERATIONS_MAX = 10_000
"""PPO iterations: a day or more at several seconds each on two cores (1024 robots)."""
LAVA_STEPS_MAX = 1_000_000
"""Lava steps of one run: several hours of ``lava-cpu`` at tens of milliseconds a step."""


@dataclass(frozen=True)
class Number:
    """An argparse type: ``kind`` (int or float) within [low, high]; ``why`` says where ``high`` comes from."""

    kind: type
    low: float
    high: float
    why: str = ""
    above_low: bool = False
    """The low end is excluded (``> low``, e.g. a positive scale)."""
    allow_inf: bool = False
    """``inf`` is a value (``high`` is then infinite): e.g. a limit that is ignored."""

    @property
    def __name__(self) -> str:  # argparse names the type in some messages
        return self.kind.__name__

    def describe(self) -> str:
        what = "an integer" if self.kind is int else "a number"
        shown = (lambda v: str(int(v))) if self.kind is int else (lambda v: f"{v:g}")
        low = f"> {shown(self.low)}" if self.above_low else f">= {shown(self.low)}"
        high = f"<= {shown(self.high)}" if math.isfinite(self.high) else ""
        bound = " and ".join(b for b in (low, high) if b)
        return f"{what} {bound}" + (f" ({self.why})" if self.why else "")

    def __call__(self, text) -> int | float:
        value = self.parse(text)
        if value is None:
            raise argparse.ArgumentTypeError(f"expected {self.describe()}, got {text!r}")
        return value

    def parse(self, text) -> int | float | None:
        """The value, or None where it is not a number in the bounds."""
        try:
            value = float(text)
        except (TypeError, ValueError):
            return None
        if math.isnan(value) or (math.isinf(value) and not self.allow_inf):
            return None
        if value > self.high or value < self.low:
            return None
        if self.above_low and value == self.low:
            return None
        if self.kind is int:
            if value != int(value):
                return None
            return int(str(text).strip()) if str(text).strip().lstrip("+-").isdigit() else int(value)
        return value


def number(kind: type, low: float, high: float, why: str = "", above_low=False, allow_inf=False) -> Number:
    """The ``type=`` of a numeric option (see ``Number``)."""
    return Number(kind, low, high, why, above_low, allow_inf)


def numbers(item: Number, count: int | None = None):
    """The ``type=`` of a comma-separated list of ``item``: the text, checked (the command splits it), or with
    ``count`` the tuple of exactly that many values."""

    def parse(text: str):
        parts = [p.strip() for p in str(text).split(",") if p.strip()]
        values = [item.parse(p) for p in parts]
        if not parts or None in values or (count is not None and len(values) != count):
            many = f"{count} " if count else ""
            raise argparse.ArgumentTypeError(
                f"expected {many}comma-separated values, each {item.describe()}, got {text!r}"
            )
        return text if count is None else tuple(values)

    parse.__name__ = "list"
    parse.bound = item
    return parse


def optional(item, off=("none", "off", "0")):
    """The ``type=`` of an option that ``none``, ``off`` or ``0`` turns off (None), else ``item`` (a ``Number``
    or a ``numbers`` list)."""

    def parse(text: str):
        return None if str(text).strip().lower() in off else item(text)

    parse.__name__ = item.__name__
    parse.bound = getattr(item, "bound", item)
    return parse


def cpus() -> int:
    from neuroflyer.cpus import available_cpus

    return available_cpus()


SEED = number(int, 0, SEED_MAX, "seeds are 32-bit")
FIRST_SEED = number(int, 0, SEED_MAX - EPISODES_MAX, "the last episode's seed must stay 32-bit")
ROBOTS = number(
    int, 1, max_num_envs(), f"half this machine's memory at {BYTES_PER_ROBOT // 1024} KiB a robot"
)
THREADS = number(int, 1, cpus(), "the CPUs this process may use")
WORKERS = number(int, 1, cpus(), "one worker per CPU this process may use; more would share cores")
CONTROL_STEPS = number(int, 1, 100_000, "control steps of a benchmark episode, hours of lava-cpu")
BATCH = number(int, 1, 1 << 20, "inputs of one batch, gigabytes at the largest")
SECONDS = number(float, 0, 3600, "an hour per measurement", above_low=True)
STALL_SECONDS = number(float, 0, 3600, "0: never; else up to an hour without a Lava step")
CHIPS = number(int, 1, 1024, "Loihi 2 chips of one system")
ROUNDS = number(int, 1, 1000, "DAgger rounds")
ROUNDS_OR_OFF = number(int, 0, 1000, "DAgger rounds; 0: none")
EPOCHS = number(int, 1, 10_000, "passes per round")
DELAY_STEPS = number(int, 1, 1000, "control steps a command waits (the nominal flight is flown anyway)")
LEARNING_RATE = number(float, 0, 1, "a step above 1 diverges", above_low=True)
RATE_OR_OFF = number(float, 0, 1, "0: off; a step above 1 diverges")
LOSS_WEIGHT = number(float, 0, 1e6, "a loss weight")
LAYERS = number(int, 0, 1000, "layers of a netx file")
EPISODES = number(int, 1, EPISODES_MAX, "about a day of flights")
ITERATIONS = number(int, 1, ITERATIONS_MAX, "about a day of training")
STEPS_PER_CONTROL = number(int, 1, MAX_STEPS_PER_CONTROL, "the reader's K limit")
RAMP_STEPS = number(int, 0, max_ramp_steps(MAX_STEPS_PER_CONTROL), "an episode's Lava steps at the largest K")
LAVA_STEPS = number(int, 1, LAVA_STEPS_MAX, "hours of lava-cpu")
REPEATS = number(int, 1, 1000, "measurements a benchmark repeats")
SCALE = number(float, 0, 1e6, "a factor of the robot's nominal value", above_low=True)
THRESHOLD = number(float, 0, fp.VTH_MANT_MAX / 64, "vThMant = 64 x threshold must fit the 24-bit state")
INPUT_GAIN = number(
    float, 0, MAX_INPUT_GAIN, "the 12-bit input saturates at |obs| < 1/64 above", above_low=True
)
STATE_TARGET = number(float, 0, fp.STATE_LIMIT, "the 24-bit state's limit", above_low=True)
MESSAGE_TARGET = number(float, 0, math.inf, "inf: no limit", above_low=True, allow_inf=True)
DITHER = number(float, 0, MAX_DITHER, "observation entries are of order 1")
OBS_LIMIT = number(float, 0, MAX_OBS_LIMIT, "observation units", above_low=True)
ANY_INT = number(int, -(2**31), 2**31 - 1, "32-bit")
ANY_FLOAT = number(float, -1e9, 1e9)

BY_DEST = {
    "steps_per_control": STEPS_PER_CONTROL,
    "mass_scale": SCALE,
    "inertia_scale": SCALE,
    "thrust_scale": SCALE,
}
"""Bounds of options that shared argument groups declare with a plain ``int``/``float``."""


def bound_plain_numbers(parser: argparse.ArgumentParser) -> None:
    """Give every option of ``parser`` and its subparsers typed plain ``int`` or ``float`` a ``Number``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                bound_plain_numbers(sub)
        elif action.type in (int, float):
            action.type = BY_DEST.get(action.dest, ANY_INT if action.type is int else ANY_FLOAT)
