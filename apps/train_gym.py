"""``neuroflyer train --env NAME``: PPO on a Gymnasium task; writes the ReLU actor to ``OUT/actor.pt``."""

from __future__ import annotations

import argparse
import dataclasses


def run(args: argparse.Namespace) -> int:
    from neuroflyer.folder_lock import check_free

    check_free(args.out, "run directory (--out)")
    from neuroflyer.apps.gym_args import refuse_unused
    from neuroflyer.apps.train import configure
    from neuroflyer.train.config import ConfigError

    refuse_unused(args, configure, USED, "train --env", ConfigError)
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

    command = shlex.join(["neuroflyer", *args.argv])
    path = train_gym(cfg, args.out, command=command, allow_package_data=args.allow_package_data)
    print(f"actor: {path}")
    return 0


USED = (
    "--env",
    "--num-envs",
    "--iterations",
    "--seed",
    "--torch-threads",
    "--steps-per-env",
    "--out",
    "--allow-package-data",
)
"""``train``'s options a Gymnasium run takes; any other given (``--resume``, ``--no-randomization``,
``--no-curriculum``, the flight conditions) is refused rather than ignored (``apps.gym_args``)."""
