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
from neuroflyer.apps.backends import BACKENDS, BATCHED_BACKENDS
from neuroflyer.apps.conditions import (
    add_condition_args,
    add_steps_per_control_arg,
    check_steps_per_control,
    conditions_from_args,
)
from neuroflyer.envs.config import TASKS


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
    add_steps_per_control_arg(parser)
    add_condition_args(parser)


def run(args: argparse.Namespace) -> int:
    from neuroflyer.envs import eval_env_config
    from neuroflyer.errors import NeuroflyerError
    from neuroflyer.paths import check_input_file, check_output_file

    if args.backend == "pd" and args.policy is not None:
        raise NeuroflyerError("the pd backend is a fixed control law and takes no --policy")
    if args.policy is not None:
        check_input_file(args.policy, "--policy")
    if args.json is not None:
        check_output_file(args.json, "--json")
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


def _fly(args: argparse.Namespace, env_cfg):
    if args.backend in BATCHED_BACKENDS:
        from neuroflyer.apps.controllers import make_controller
        from neuroflyer.envs import fly

        controller = make_controller(args.backend, args.policy, 1, env_cfg, args.steps_per_control)
        return fly(controller, env_cfg, [args.seed])[0]
    from neuroflyer.apps.closed_loop import fly_lava_episodes

    k = args.steps_per_control
    return fly_lava_episodes(args.backend, args.policy, env_cfg, [args.seed], steps_per_control=k)[0]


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
            f"control step; compile {timing['compile_s']:.2f} s, start-up {timing['startup_s']:.2f} s"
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
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_name(args.json.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=2))
    tmp.replace(args.json)
