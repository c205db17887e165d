"""``neuroflyer export``: convert a trained actor checkpoint into a netx SDNN file and print its report."""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

import numpy as np

from neuroflyer.apps import bounds
from neuroflyer.apps.precision_args import add_precision_args, precision_kwargs, with_levers
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.sigma_delta import add_argument as add_sigma_delta_argument


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True, type=Path, help="rsl-rl checkpoint written by `train`")
    parser.add_argument("--out", required=True, type=Path, help="netx file to write (.net)")
    parser.add_argument(
        "--threshold", type=bounds.THRESHOLD, default=0.1, help="hidden delta threshold (default 0.1)"
    )
    parser.add_argument(
        "--input-threshold",
        type=bounds.THRESHOLD,
        default=None,
        help="input layer threshold (default: --threshold)",
    )
    parser.add_argument(
        "--steps-per-control", type=bounds.STEPS_PER_CONTROL, default=4, help="Lava steps per control step"
    )
    parser.add_argument(
        "--input-gain",
        type=bounds.INPUT_GAIN,
        default=None,
        help="fixed input gain (default: 24 with the default --obs-limit, that limit's own with another, "
        "calibrated with --plain)",
    )
    parser.add_argument(
        "--no-rescale", action="store_true", help="export the weights unscaled (must fit 8 bit)"
    )
    parser.add_argument(
        "--greedy-scales", action="store_true", help="largest scales the limits allow, without the search"
    )
    parser.add_argument(
        "--state-target",
        type=bounds.STATE_TARGET,
        default=None,
        help="largest calibrated state (24-bit limit 32; default 30, per neuron at 0.8 of it; --plain: 24)",
    )
    parser.add_argument(
        "--message-target",
        type=bounds.MESSAGE_TARGET,
        default=7.5,
        help="largest calibrated per-step change (16-bit limit 8); 'inf' ignores the width (simulation only)",
    )
    parser.add_argument(
        "--calibration-obs",
        type=Path,
        default=None,
        help=".npy (n, 12) observations instead of flying episodes",
    )
    parser.add_argument(
        "--calibration-seeds",
        type=bounds.EPISODES,
        default=400,
        help="random-goal episodes to record (default 400: with 100 the states of unseen goals rose 1.26x "
        "above the calibrated peak, with 400 1.15x)",
    )
    add_sigma_delta_argument(parser)  # the model the scale search emulates and the report is measured with
    add_precision_args(parser)


def calibration_observations(actor, args: argparse.Namespace) -> np.ndarray:
    """Observations for calibration: from ``--calibration-obs`` or recorded by flying the float actor."""
    if args.calibration_obs is not None:
        try:
            return np.load(args.calibration_obs)
        except (OSError, ValueError) as exc:
            raise NetxError(f"cannot read calibration observations {args.calibration_obs}: {exc}") from exc
    from neuroflyer.netx.calibration import CALIBRATION_SEED0, record_observations

    return record_observations(actor, range(CALIBRATION_SEED0, CALIBRATION_SEED0 + args.calibration_seeds))


def conversion_config(args: argparse.Namespace):
    """The ``ConversionConfig`` the options ask for, checked (``NetxError`` for one no conversion can use)."""
    from neuroflyer.netx.convert import ConversionConfig
    from neuroflyer.netx.rescale import ScaleLimits

    config = ConversionConfig(
        threshold=args.threshold,
        input_threshold=args.input_threshold,
        steps_per_control=args.steps_per_control,
        rescale=not args.no_rescale,
        search_scales=not args.greedy_scales,
        sigma_delta=args.sigma_delta,
    )
    config = dataclasses.replace(config, limits=ScaleLimits(message_target=args.message_target))
    config = with_levers(config, precision_kwargs(args))  # the precision levers (issue 12)
    config.check()
    return config


def check_arguments(args: argparse.Namespace):
    """Every option and path checked before the policy is loaded or a calibration episode flown."""
    from neuroflyer.paths import check_input_file, check_output_file

    config = conversion_config(args)
    check_output_file(args.out, "--out")
    check_input_file(args.policy, "--policy")
    if args.calibration_obs is not None:
        check_input_file(args.calibration_obs, "--calibration-obs")
    elif args.calibration_seeds < 1:
        raise NetxError(f"--calibration-seeds must be at least 1, got {args.calibration_seeds}")
    return config


def run(args: argparse.Namespace) -> int:
    from neuroflyer.models.actor import load_policy
    from neuroflyer.netx.convert import convert_actor
    from neuroflyer.netx.report import format_report

    # NetxError, OutputPathError and CheckpointError are printed by the CLI as one line with exit status 2.
    config = check_arguments(args)
    policy = load_policy(args.policy)
    obs = calibration_observations(policy.actor, args)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Written beside the target and renamed at the end: a refused or interrupted conversion leaves no half file
    # and never replaces a good one.
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        result = convert_actor(
            policy.actor, obs, tmp, config, source_sha256=policy.sha256, source_path=str(policy.path)
        )
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    print(f"wrote {out} (from {policy.path}, sha256 {policy.sha256[:12]})")
    print(format_report(result.meta.report))
    return 0
