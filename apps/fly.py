"""``neuroflyer fly``: one episode with one backend; prints pose errors and timing, optionally a JSON record.

The JSON record is written whatever ends the flight: a failure, a diverged simulation or an interrupt leaves
the episode flown so far, marked ``"partial": true`` with the error that stopped it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from neuroflyer.apps import bounds
from neuroflyer.apps.condition_flags import (
    add_condition_args,
    add_steps_per_control_arg,
    check_steps_per_control,
    conditions_from_args,
)
from neuroflyer.apps.lava_args import (
    add_board_args,
    add_run_args,
    add_sdnn_model_arg,
    board_from_args,
    lava_options,
)
from neuroflyer.envs.config import TASKS
from neuroflyer.processes.backends import BACKENDS, LAVA_BACKENDS


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", choices=BACKENDS, default="emulator", help="who computes the actions")
    parser.add_argument(
        "--policy",
        type=Path,
        default=None,
        help="torch checkpoint (torch) or netx file (SDNN backends); default: the shipped one. pd takes none",
    )
    parser.add_argument("--task", choices=TASKS, default="undock")
    parser.add_argument(
        "--seed", type=bounds.SEED, default=0, help="episode seed, >= 0 (fixes a random goal)"
    )
    parser.add_argument("--json", type=Path, default=None, help="write the episode, per-step errors included")
    from neuroflyer.paths import add_package_data_flag

    add_package_data_flag(parser)
    add_steps_per_control_arg(parser)
    add_condition_args(parser)
    add_run_args(parser)
    add_sdnn_model_arg(parser)
    add_board_args(parser)


def run(args: argparse.Namespace) -> int:
    from neuroflyer.envs import eval_env_config
    from neuroflyer.errors import NeuroflyerError
    from neuroflyer.paths import JSON, check_input_file, check_output

    if args.backend == "pd" and args.policy is not None:
        raise NeuroflyerError("the pd backend is a fixed control law and takes no --policy")
    # Before anything else: a loihi2 run without lava-loihi or without a board is refused here.
    args.loihi2 = board_from_args(args, [args.backend])
    args.lava = lava_options(args, [args.backend])
    if args.backend not in LAVA_BACKENDS and args.sdnn_model is not None:
        raise NeuroflyerError(f"--sdnn-model chooses a Lava backend's SDNN model; {args.backend} has none")
    if args.policy is not None:
        check_input_file(args.policy, "--policy")
    if args.json is not None:
        check_output(args.json, "--json", JSON, [("--policy", _policy_file(args))], args.allow_package_data)
    conditions = conditions_from_args(args)
    env_cfg = eval_env_config(args.task, **conditions)
    args.steps_per_control = check_steps_per_control(
        args.steps_per_control, [args.backend], args.policy, conditions
    )
    t0 = time.perf_counter()
    try:
        episode = _fly(args, env_cfg)
    except BaseException as exc:
        flown = getattr(exc, "episodes", None)
        if args.json is not None and flown:
            _write_json(args, flown[-1], time.perf_counter() - t0, error=f"{type(exc).__name__}: {exc}")
        raise
    wall = time.perf_counter() - t0
    _print(args, episode, wall)
    if args.json is not None:
        _write_json(args, episode, wall)
    return 0


def _policy_file(args: argparse.Namespace) -> Path | None:
    """The file the backend flies (the shipped one by default; None for pd)."""
    if args.policy is not None or args.backend == "pd":
        return args.policy
    from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY

    return DEFAULT_POLICY if args.backend == "torch" else DEFAULT_NET


def _fly(args: argparse.Namespace, env_cfg):
    from neuroflyer.netx.loihi2 import apply_host, loihi2_session
    from neuroflyer.processes.backends import fly_episodes

    if args.backend == "loihi2":
        apply_host(args.loihi2)
    # One episode is a timing pass: no profiler (eval's power pass attaches them).
    with loihi2_session(args.loihi2, profile=False):
        flown = fly_episodes(
            args.backend, env_cfg, [args.seed], args.policy, args.steps_per_control, args.lava
        )
    return flown[0]


def _print(args: argparse.Namespace, episode, wall: float) -> None:
    steps = len(episode.steps)
    print(
        f"{args.backend} {args.task} seed {args.seed}: final error {100 * episode.final_position_m:.3f} cm, "
        f"{episode.final_orientation_deg:.3f} deg; RMSE {100 * episode.rmse_position_m:.2f} cm, "
        f"{episode.rmse_orientation_deg:.2f} deg; {'success' if episode.success else 'no success'} "
        f"(2 cm and 1 deg)"
    )
    print(
        f"{steps} control steps in {wall:.2f} s wall, set-up included ({1e3 * wall / steps:.2f} ms per control step)"
    )
    timing = episode.timing
    if timing:
        print(
            f"Lava: {timing['ms_per_lava_step']:.3f} ms per Lava step x {timing['steps_per_control']} steps per "
            f"control step (SDNN model {timing['sdnn_model']}); compile {timing['compile_s']:.2f} s, start-up "
            f"{timing['startup_s']:.2f} s"
        )


def _write_json(args: argparse.Namespace, episode, wall: float, error: str | None = None) -> None:
    record = {
        "backend": args.backend,
        **episode.summary(),
        "error": error,
        "position_error_m": episode.position_error_m.tolist(),
        "orientation_error_deg": episode.orientation_error_deg.tolist(),
        "actions": episode.actions.tolist(),
        "wall_s": wall,
        "timing": episode.timing,
        "counts": episode.counts,
    }
    from neuroflyer.atomic import write_text

    args.json.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.json, json.dumps(record, indent=2))
