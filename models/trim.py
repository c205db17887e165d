"""Trim a trained actor so that the robot at rest at its goal commands no force and no torque.

At the goal at rest every observation entry is zero and the right action is zero. PPO leaves the actor's output
there at about 1 % of the fan limits (its exploration noise is larger, so nothing in training pins it down),
and a memoryless policy then parks the robot wherever its output crosses zero: for the policy trained under
flight conditions 0.04 cm and 0.05 degrees from every goal. The trim subtracts the actor's output at zero from
its last layer's bias; the ReLU network is otherwise unchanged, so its output at zero becomes exactly zero and
a nominal flight ends on the goal. Everything else the actor does moves by that same constant, about 0.01.

Run it on a checkpoint of ``neuroflyer train``; the trimmed file stays a loadable, convertible checkpoint and
records what was removed in ``infos.neuroflyer.trim``::

    ./nf python -m neuroflyer.models.trim runs/ppo/model_799.pt models/policies/astrobee_ppo.pt --allow-package-data
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from neuroflyer.atomic import atomic_path
from neuroflyer.errors import NeuroflyerError
from neuroflyer.models.actor import (
    CheckpointError,
    checked_actor_state,
    file_sha256,
    make_actor,
    read_checkpoint,
)
from neuroflyer.paths import TORCH, add_package_data_flag, check_output

LAST_BIAS = "actor.4.bias"
"""The output layer's bias in rsl-rl's ``ActorCritic`` state dict (actor: Linear, ReLU, Linear, ReLU, Linear)."""


def output_at_goal(actor_state: dict) -> torch.Tensor:
    """(6,) the actor's output for the all-zero observation (at rest at the goal)."""
    actor = make_actor()
    actor.load_state_dict(actor_state)
    with torch.no_grad():
        return actor(torch.zeros(1, actor[0].in_features))[0]


def trim_checkpoint(src: str | Path, dst: str | Path) -> torch.Tensor:
    """Write ``src`` trimmed to ``dst``; returns the output removed (the untrimmed actor's output at zero)."""
    ckpt = read_checkpoint(src)
    actor_state, info = checked_actor_state(ckpt, src)
    if "trim" in info:
        raise CheckpointError(f"{src} is already trimmed")
    removed = output_at_goal(actor_state)
    ckpt["model_state_dict"][LAST_BIAS] = ckpt["model_state_dict"][LAST_BIAS] - removed
    ckpt["infos"]["neuroflyer"]["trim"] = {
        "removed_output": removed.tolist(),
        "source": str(src),
        "source_sha256": file_sha256(src),
    }
    with atomic_path(dst) as tmp:
        torch.save(ckpt, tmp)
    return removed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m neuroflyer.models.trim", description=__doc__.splitlines()[0]
    )
    parser.add_argument("src", type=Path, help="checkpoint written by neuroflyer train")
    parser.add_argument("dst", type=Path, help="where the trimmed checkpoint goes")
    add_package_data_flag(parser)
    args = parser.parse_args(argv)
    try:
        check_output(args.dst, "dst", TORCH, [("src", args.src)], args.allow_package_data)
        removed = trim_checkpoint(args.src, args.dst)
    except NeuroflyerError as exc:
        print(f"neuroflyer.models.trim: {exc}", file=sys.stderr)
        return 2
    print(f"removed output at the goal {[round(float(x), 6) for x in removed]}; wrote {args.dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
