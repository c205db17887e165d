"""``neuroflyer fly``: one episode with one backend; prints pose errors and timing, optionally a JSON record."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from neuroflyer.apps.backends import BACKENDS, BATCHED_BACKENDS
from neuroflyer.apps.evaluate import add_dynamics_args
from neuroflyer.envs.config import TASKS


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", choices=BACKENDS, default="emulator", help="who computes the actions")
    parser.add_argument(
        "--policy", type=Path, default=None, help="torch checkpoint or netx file (default: the shipped one)"
    )
    parser.add_argument("--task", choices=TASKS, default="undock")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (fixes a random goal)")
    parser.add_argument("--json", type=Path, default=None, help="write the episode, per-step errors included")
    add_dynamics_args(parser)


def run(args: argparse.Namespace) -> int:
    from neuroflyer.apps.controllers import make_controller
    from neuroflyer.envs import eval_env_config, fly

    env_cfg = eval_env_config(
        args.task,
        mass_scale=args.mass_scale,
        inertia_scale=args.inertia_scale,
        thrust_scale=args.thrust_scale,
    )
    t0 = time.perf_counter()
    if args.backend in BATCHED_BACKENDS:
        controller = make_controller(args.backend, args.policy, 1, env_cfg)
        episode = fly(controller, env_cfg, [args.seed])[0]
        timing = {}
    else:
        from neuroflyer.apps.closed_loop import fly_lava_episodes

        episode = fly_lava_episodes(args.backend, args.policy, env_cfg, [args.seed])[0]
        timing = episode.timing
    wall = time.perf_counter() - t0
    steps = len(episode.position_error_m)
    print(
        f"{args.backend} {args.task} seed {args.seed}: final error {100 * episode.final_position_m:.3f} cm, "
        f"{episode.final_orientation_deg:.3f} deg; RMSE {100 * episode.rmse_position_m:.2f} cm, "
        f"{episode.rmse_orientation_deg:.2f} deg; {'success' if episode.success else 'no success'} "
        f"(2 cm and 1 deg)"
    )
    print(
        f"{steps} control steps in {wall:.2f} s wall, set-up included ({1e3 * wall / steps:.2f} ms per control step)"
    )
    if timing:
        print(
            f"Lava: {timing['ms_per_lava_step']:.3f} ms per Lava step x {timing['steps_per_control']} steps per "
            f"control step; compile {timing['compile_s']:.2f} s, start-up {timing['startup_s']:.2f} s"
        )
    if args.json:
        record = {
            "backend": args.backend,
            **episode.summary(),
            "position_error_m": episode.position_error_m.tolist(),
            "orientation_error_deg": episode.orientation_error_deg.tolist(),
            "actions": episode.actions.tolist(),
            "wall_s": wall,
            "timing": timing,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record, indent=2))
    return 0
