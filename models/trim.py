"""The trim: the last bias set so that the controller, at rest at its goal (every observation entry 0),
commands what it should there. One idea, used twice::

    b' = target - raw / scale        raw: the output at obs = 0 without the bias, scale: what it is divided by

- the trained actor (``trim_checkpoint``, applied by ``neuroflyer train`` to its last checkpoint): target 0,
  scale 1. PPO leaves the actor's output at the goal at about 1 % of the fan limits (its exploration noise is
  larger, so nothing in training pins it down), and a memoryless policy then parks the robot wherever its
  output crosses zero: for the policy trained under flight conditions 0.04 cm and 0.05 degrees from every goal.
  The rest of the network is unchanged, so everything else it does moves by that constant, about 0.01.
- the SDNN's host output bias (the conversion's trim stage, ``netx.convert``): target the ANN's action at
  obs = 0, raw the fixed-point network's steady output there, scale the output scale. Quantization and the
  thresholds leave an offset there that would be a constant force at the goal; the host adds the bias anyway
  (netx's Sigma has none), so correcting it costs nothing on the chip.

The trimmed checkpoint stays loadable and convertible and records what was removed in
``infos.neuroflyer.trim``::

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
    make_actor,
    read_checkpoint,
)
from neuroflyer.paths import TORCH, add_package_data_flag, check_output, file_sha256

LAST_BIAS = "actor.4.bias"
"""The output layer's bias in rsl-rl's ``ActorCritic`` state dict (actor: Linear, ReLU, Linear, ReLU, Linear)."""


def bias_for(target, raw, scale=1.0):
    """``target - raw / scale``: the bias that makes ``raw / scale + bias`` equal ``target`` at the goal (numpy
    arrays or torch tensors)."""
    return target - raw / scale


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
    bias = ckpt["model_state_dict"][LAST_BIAS]
    ckpt["model_state_dict"][LAST_BIAS] = bias_for(0.0, removed - bias)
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
