"""``neuroflyer train --env NAME``: PPO on a Gymnasium task; writes the ReLU actor to ``OUT/actor.pt``."""

from __future__ import annotations

import argparse
import dataclasses


def run(args: argparse.Namespace) -> int:
    from neuroflyer.folder_lock import check_free

    check_free(args.out, "run directory (--out)")
    refused = [flag for flag, given in _ASTROBEE_ONLY.items() if getattr(args, given, None)]
    if refused:
        from neuroflyer.train.config import ConfigError

        raise ConfigError(f"{refused[0]} is an Astrobee option; a Gymnasium run (--env) does not take it")
    from neuroflyer.envs.gym_env import make_env
    from neuroflyer.train.gym_config import GymTrainConfig
    from neuroflyer.train.gym_runner import train_gym

    make_env(args.env).close()  # an unknown id or unusable spaces end the command here, in one line
    overrides = {
        "num_envs": args.num_envs,
        "iterations": args.iterations,
        "seed": args.seed,
        "torch_threads": args.torch_threads,
        "num_steps_per_env": args.steps_per_env,
    }
    cfg = dataclasses.replace(
        GymTrainConfig(env=args.env), **{k: v for k, v in overrides.items() if v is not None}
    )
    import shlex

    path = train_gym(cfg, args.out, command=shlex.join(["neuroflyer", *args.argv]))
    print(f"actor: {path}")
    return 0


_ASTROBEE_ONLY = {
    "--resume": "resume",
    "--no-randomization": "no_randomization",
    "--no-curriculum": "no_curriculum",
}
"""Options of the Astrobee run that a Gymnasium run refuses rather than ignores."""
