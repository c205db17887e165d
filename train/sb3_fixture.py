"""Training a stable-baselines3 TD3 or SAC actor for a Gymnasium task, as another trainer's test fixture.

::

    ./nf python -m neuroflyer.train.sb3_fixture --algo td3 --env Hopper-v4 --steps 80000 --seed 1 \\
        --out /tmp/hopper_td3.zip [--export models/policies/gym/hopper_td3.pt]

SB3's own defaults, except what the command states: a 256-256 ReLU actor and critic (``net_arch``; TD3's
default is 400-300), ``learning_starts`` = ``LEARNING_STARTS`` steps of uniform random actions, and for TD3
Gaussian action noise of SD ``TD3_NOISE`` (SB3's TD3 default has none, and explores nothing). One torch
thread, one environment, ``seed`` given to SB3 (which seeds torch, numpy and the env). ``--out`` receives SB3's
``model.save`` zip; ``--export`` also writes its deterministic actor, read back by
``neuroflyer.models.sb3_actor`` (nothing in the zip unpickled), as a plain-tensor actor file
(``neuroflyer.models.gym_actor``), which is small enough to ship. stable-baselines3 is in the dev group only.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

LEARNING_STARTS = 10_000
"""Steps of uniform random actions before the first update (the RL Zoo's MuJoCo setting)."""
TD3_NOISE = 0.1
"""SD of TD3's Gaussian exploration noise on the [-1, 1] action (the TD3 paper's and the RL Zoo's)."""
NET_ARCH = (256, 256)
"""Hidden layers of the actor and of each critic."""


def train(algo: str, env_id: str, steps: int, seed: int, out: Path) -> float:
    """Train and ``model.save(out)``; the wall-clock seconds of ``learn``."""
    import gymnasium
    import numpy as np
    import torch

    try:
        import stable_baselines3 as sb3
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError as exc:
        raise SystemExit("stable-baselines3 is in the dev group: `.tools/bin/uv sync --group dev`") from exc
    torch.set_num_threads(1)
    env = gymnasium.make(env_id)
    kwargs = {"policy_kwargs": {"net_arch": list(NET_ARCH)}, "learning_starts": LEARNING_STARTS}
    if algo == "td3":
        n = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), TD3_NOISE * np.ones(n))
    cls = {"td3": sb3.TD3, "sac": sb3.SAC}[algo]
    model = cls("MlpPolicy", env, seed=seed, verbose=1, device="cpu", **kwargs)
    start = time.perf_counter()
    model.learn(total_timesteps=steps, log_interval=10)
    wall = time.perf_counter() - start
    model.save(out)
    return wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m neuroflyer.train.sb3_fixture", description=__doc__)
    parser.add_argument("--algo", choices=("td3", "sac"), required=True)
    parser.add_argument("--env", required=True, metavar="NAME", help="a Gymnasium id, e.g. Hopper-v4")
    parser.add_argument("--steps", type=int, required=True, help="environment steps of training")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True, help="SB3's zip (model.save)")
    parser.add_argument(
        "--export", type=Path, default=None, help="also write the actor as a plain-tensor file"
    )
    args = parser.parse_args(argv)
    if args.out.suffix != ".zip":
        parser.error("--out must end in .zip (SB3 appends it otherwise)")
    for path in (args.out, args.export):
        if path is not None and path.exists():
            parser.error(f"{path} exists")
    wall = train(args.algo, args.env, args.steps, args.seed, args.out)
    print(f"trained {args.steps} steps in {wall:.0f} s; wrote {args.out}")
    if args.export is not None:
        from neuroflyer.models.sb3_actor import export_sb3_actor

        command = shlex.join(["python", "-m", "neuroflyer.train.sb3_fixture", *(argv or sys.argv[1:])])
        extra = {"env": args.env, "command": command, "seed": args.seed, "steps": args.steps}
        export_sb3_actor(args.out, args.export, extra)
        print(f"wrote {args.export}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
