"""``neuroflyer train``: PPO on the Astrobee task."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--num-envs", type=int, default=None, help="robots in parallel (default 1024)")
    parser.add_argument("--iterations", type=int, default=None, help="PPO iterations (default 400)")
    parser.add_argument(
        "--seed", type=int, default=None, help="seed of torch and the environment (default 1)"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"), help="run directory (default runs/ppo)")
    parser.add_argument("--resume", type=Path, default=None, help="continue from this checkpoint")
    parser.add_argument("--no-randomization", action="store_true", help="train on the nominal robot only")
    parser.add_argument("--no-curriculum", action="store_true", help="full goal ranges from the start")
    parser.add_argument("--torch-threads", type=int, default=None, help="torch intra-op threads (default 2)")


def run(args: argparse.Namespace) -> int:
    from neuroflyer.train.config import TrainConfig
    from neuroflyer.train.runner import read_checkpoint_config, train

    # A CheckpointError (missing, corrupt or mismatching --resume) is printed by the CLI with exit status 2.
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
    if args.no_randomization:
        env = dataclasses.replace(
            cfg.env, randomization=dataclasses.replace(cfg.env.randomization, enabled=False)
        )
        cfg = dataclasses.replace(cfg, env=env)
    if args.no_curriculum:
        cfg = dataclasses.replace(cfg, curriculum=dataclasses.replace(cfg.curriculum, enabled=False))
    try:
        last = train(cfg, args.out, resume=args.resume)
    except KeyboardInterrupt:
        return 130
    print(f"last checkpoint: {last}")
    return 0
