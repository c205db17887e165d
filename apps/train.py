"""``neuroflyer train``: PPO on the Astrobee task, or on a Gymnasium task with ``--env`` (``apps.train_gym``)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from neuroflyer.apps import bounds


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--num-envs", type=bounds.ROBOTS, default=None, help="robots in parallel (default 1024)"
    )
    parser.add_argument(
        "--iterations", type=bounds.ITERATIONS, default=None, help="PPO iterations (default 400)"
    )
    parser.add_argument(
        "--seed", type=bounds.SEED, default=None, help="seed of torch and the environment (default 1)"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"), help="run directory (default runs/ppo)")
    parser.add_argument(
        "--env", default=None, metavar="NAME", help="train on this Gymnasium task instead (e.g. Hopper-v4)"
    )
    parser.add_argument(
        "--steps-per-env",
        type=bounds.CONTROL_STEPS,
        default=None,
        help="with --env: control steps per environment and iteration (default 256)",
    )
    parser.add_argument("--resume", type=Path, default=None, help="continue from this checkpoint")
    parser.add_argument("--no-randomization", action="store_true", help="train on the nominal robot only")
    parser.add_argument("--no-curriculum", action="store_true", help="full goal ranges from the start")
    parser.add_argument(
        "--torch-threads", type=bounds.THREADS, default=None, help="torch intra-op threads (default 2)"
    )
    from neuroflyer.paths import add_package_data_flag

    add_package_data_flag(parser)
    from neuroflyer.apps.condition_flags import add_condition_args

    # Fixed conditions for every robot; training's randomisation (train.config.TRAINING_RANDOMIZATION) adds to them.
    add_condition_args(parser)


def run(args: argparse.Namespace) -> int:
    if args.env is not None:
        from neuroflyer.apps import train_gym

        return train_gym.run(args)
    from neuroflyer.folder_lock import check_free

    check_free(args.out, "run directory (--out)")  # before torch loads: a second run is refused at once
    from neuroflyer.train.checkpoint import read_checkpoint_config
    from neuroflyer.train.config import TrainConfig
    from neuroflyer.train.runner import train

    # Bad values, a bad --out and a missing, corrupt or mismatching --resume raise NeuroflyerErrors before any
    # work starts; the CLI prints them as one line with exit status 2.
    cfg = read_checkpoint_config(args.resume) if args.resume else TrainConfig()
    overrides = {
        k: v
        for k, v in {
            "num_envs": args.num_envs,
            "iterations": args.iterations,
            "seed": args.seed,
            "torch_threads": args.torch_threads,
        }.items()
        if v is not None
    }
    cfg = dataclasses.replace(cfg, **overrides)
    from neuroflyer.apps.condition_flags import conditions_from_args

    conditions = conditions_from_args(args, episode_length=cfg.env.episode_length)
    if conditions:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, **conditions))
    if args.no_randomization:
        env = dataclasses.replace(
            cfg.env, randomization=dataclasses.replace(cfg.env.randomization, enabled=False)
        )
        cfg = dataclasses.replace(cfg, env=env)
    if args.no_curriculum:
        cfg = dataclasses.replace(cfg, curriculum=dataclasses.replace(cfg.curriculum, enabled=False))
    # An interrupt (Ctrl-C, SIGTERM, SIGHUP) propagates once the last finished iteration is saved, so that the
    # CLI exits with 130 or 128 + the signal's number.
    last = train(cfg, args.out, resume=args.resume, allow_package_data=args.allow_package_data)
    print(f"last checkpoint: {last}")
    from neuroflyer.models.trim import trim_checkpoint

    policy = Path(args.out) / "policy.pt"  # the last checkpoint trimmed (models.trim): the one to convert
    trim_checkpoint(last, policy)
    print(f"trimmed policy: {policy}")
    return 0
