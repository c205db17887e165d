"""Every numeric option of every subcommand has a bound (``apps.bounds``), found by walking the real parsers: 0,
-1, NaN, inf, 1e20 and a non-number each end in argparse's one line and exit 2, or parse to a value inside
the bound, which the error states."""

from __future__ import annotations

import argparse
import math

import pytest

from neuroflyer.apps import bounds
from neuroflyer.apps.cli import COMMANDS, build_parser
from neuroflyer.apps.precision_args import NO_LIMIT

ABSURD = ("0", "-1", "nan", "inf", "1e20", "many")
REQUIRED = {"export": ["--policy", "p.pt", "--out", "o.net"], "verify": ["f.net"]}
REQUIRED["sweep"] = REQUIRED["finetune"] = REQUIRED["export"]


def _bound_of(action) -> bounds.Number | None:
    return action.type if isinstance(action.type, bounds.Number) else getattr(action.type, "bound", None)


def numeric_options() -> list[tuple[list[str], argparse.ArgumentParser, argparse.Action]]:
    """(command words, its parser, the option) for every option whose type is a number."""
    found = []
    for name in COMMANDS:
        parser = build_parser([name])
        bounds.bound_plain_numbers(parser)
        stack = [([], parser)]
        while stack:
            words, p = stack.pop()
            for action in p._actions:
                if isinstance(action, argparse._SubParsersAction):
                    stack += [([*words, w], sub) for w, sub in action.choices.items()]
                elif action.type is not None and action.option_strings and _bound_of(action) is not None:
                    found.append((words, p, action))
    return found


OPTIONS = numeric_options()


def test_every_numeric_option_has_its_own_bound():
    generic = [
        (w, a.option_strings[0]) for w, p, a in OPTIONS if _bound_of(a) in (bounds.ANY_INT, bounds.ANY_FLOAT)
    ]
    assert not generic, f"options with only the generic bound: {generic}"
    names = {a.option_strings[0] for _, _, a in OPTIONS}
    # the options the issue found unbounded, among all the others
    assert {
        "--num-envs",
        "--iterations",
        "--seed",
        "--torch-threads",
        "--steps-per-control",
        "--ramp-steps",
    } <= names
    assert len(OPTIONS) >= 40


@pytest.mark.parametrize("value", ABSURD)
def test_absurd_values_are_refused_in_one_line_or_parse_within_the_bound(value, capsys):
    accepted = []
    for _, parser, action in OPTIONS:
        argv = [*REQUIRED.get(parser.prog.split()[1], []), action.option_strings[0], value]
        bound = _bound_of(action)
        try:
            parsed = getattr(parser.parse_args(argv), action.dest)
        except SystemExit as exc:
            err = capsys.readouterr().err.strip()
            assert exc.code == 2 and len(err.splitlines()) == 1, err
            assert bound.describe() in err or "comma-separated" in err, err  # the bound is printed
            continue
        accepted.append(action.option_strings[0])
        items = parsed if isinstance(parsed, tuple) else [parsed]
        for item in items:
            if item is None or item == NO_LIMIT:  # an "off" value (--obs-limit 0)
                continue
            number = float(item) if not isinstance(item, str) else float(item.split(",")[0])
            assert bound.low <= number <= bound.high and not math.isnan(number), (action.option_strings, item)
    unlimited = {a.option_strings[0] for _, _, a in OPTIONS if _bound_of(a).allow_inf}
    if value in ("nan", "many", "-1"):
        assert not accepted, f"{value} accepted by {accepted}"
    if value in ("inf", "1e20"):  # only where inf means "no limit"
        assert set(accepted) <= unlimited, accepted


def test_the_bounds_follow_the_machine_and_the_episode():
    from neuroflyer.cpus import available_cpus
    from neuroflyer.envs.config import EnvConfig
    from neuroflyer.netx.host import MAX_STEPS_PER_CONTROL
    from neuroflyer.train.limits import BYTES_PER_ROBOT, memory_bytes

    assert bounds.THREADS.high == available_cpus()
    assert bounds.ROBOTS.high == memory_bytes() // 2 // BYTES_PER_ROBOT
    assert bounds.RAMP_STEPS.high == MAX_STEPS_PER_CONTROL * EnvConfig().episode_length
    assert bounds.SEED.high == 2**32 - 1
    assert bounds.SEED("4294967295") == 2**32 - 1 and bounds.SEED("1e3") == 1000
    with pytest.raises(argparse.ArgumentTypeError, match=r"<= 4294967295 \(seeds are 32-bit\)"):
        bounds.SEED("4294967296")
