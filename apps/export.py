"""``neuroflyer export``: convert a trained actor checkpoint into a netx SDNN file and print its report."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from neuroflyer.apps.precision_args import add_recipe_args, recipe_from_args
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.sigma_delta import add_argument as add_sigma_delta_argument


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True, type=Path, help="rsl-rl checkpoint written by `train`")
    parser.add_argument("--out", required=True, type=Path, help="netx file to write (.net)")
    parser.add_argument(
        "--calibration-obs",
        type=Path,
        default=None,
        help=".npy observations, (n, 12) or (episodes, steps, 12), instead of flying episodes",
    )
    add_sigma_delta_argument(parser)  # the model the scale search emulates and the report is measured with
    add_recipe_args(parser)
    from neuroflyer.paths import add_package_data_flag

    add_package_data_flag(parser)


def calibration_observations(actor, args: argparse.Namespace, recipe=None) -> np.ndarray:
    """Observations for calibration: from ``--calibration-obs`` or recorded by flying the float actor
    (the recipe's calibrate stage)."""
    if args.calibration_obs is not None:
        from neuroflyer.paths import check_input_file

        check_input_file(args.calibration_obs, "--calibration-obs")  # a FIFO would block np.load
        try:
            return np.load(args.calibration_obs)
        except (OSError, ValueError) as exc:
            raise NetxError(f"cannot read calibration observations {args.calibration_obs}: {exc}") from exc
    from neuroflyer.apps.calibration import calibrate

    return calibrate(actor, recipe or recipe_from_args(args))


def check_arguments(args: argparse.Namespace):
    """Every option and path checked before the policy is loaded or a calibration episode flown."""
    from neuroflyer.paths import HDF5, check_input_file, check_output

    recipe = recipe_from_args(args)
    check_output(args.out, "--out", HDF5, input_files(args), args.allow_package_data)
    check_input_file(args.policy, "--policy")
    if args.calibration_obs is not None:
        check_input_file(args.calibration_obs, "--calibration-obs")
    return recipe


def input_files(args: argparse.Namespace) -> list[tuple[str, Path | None]]:
    """The files the conversion reads, as ``(option, path)``: no output may be one of them."""
    return [("--policy", args.policy), ("--calibration-obs", args.calibration_obs)]


def run(args: argparse.Namespace) -> int:
    from neuroflyer.atomic import atomic_path
    from neuroflyer.models.actor import load_policy
    from neuroflyer.netx.conversion_report import format_report
    from neuroflyer.netx.convert import convert_actor

    # NetxError, OutputPathError and CheckpointError are printed by the CLI as one line with exit status 2.
    recipe = check_arguments(args)
    policy = load_policy(args.policy)
    obs = calibration_observations(policy.actor, args, recipe)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Written beside the target and renamed at the end: a refused or interrupted conversion leaves no half file
    # and never replaces a good one.
    with atomic_path(out) as tmp:
        result = convert_actor(
            policy.actor, obs, tmp, recipe, source_sha256=policy.sha256, source_path=str(policy.path)
        )
    print(f"wrote {out} (from {policy.path}, sha256 {policy.sha256[:12]})")
    print(format_report(result.meta.report))
    return 0
