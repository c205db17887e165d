"""``neuroflyer bench train``: PPO collection and update throughput, next to the bare environment's.

Collection is policy inference + environment stepping + rollout storage; update is rsl-rl's PPO epochs over
the collected batch. The bare environment stepped with zero actions in the same process is the baseline.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np

from neuroflyer.apps import bounds


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--num-envs", type=bounds.ROBOTS, default=1024)
    parser.add_argument(
        "--iterations", type=bounds.ITERATIONS, default=5, help="PPO iterations measured (after one warm-up)"
    )
    parser.add_argument(
        "--torch-threads",
        type=bounds.numbers(bounds.THREADS),
        default="1,2",
        help="comma-separated thread counts to compare",
    )


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from neuroflyer.envs import ACTION_DIM, AstrobeeEnv
    from neuroflyer.models.threads import torch_threads
    from neuroflyer.train.config import TrainConfig
    from neuroflyer.train.runner import AstrobeeRunner
    from neuroflyer.train.vec_env import AstrobeeVecEnv

    base = TrainConfig(num_envs=args.num_envs, iterations=args.iterations + 1, save_interval=10**9)
    env = AstrobeeEnv(base.env, num_envs=args.num_envs)
    zeros = np.zeros((args.num_envs, ACTION_DIM))
    env.step(zeros)
    t0 = time.perf_counter()
    for _ in range(base.num_steps_per_env):
        env.step(zeros)
    env_rate = args.num_envs * base.num_steps_per_env / (time.perf_counter() - t0)
    env.close()
    print(f"bare environment: {env_rate:,.0f} steps/s")

    for threads in (int(t) for t in args.torch_threads.split(",")):
        cfg = dataclasses.replace(base, torch_threads=threads)
        times: list[tuple[float, float]] = []

        class Timed(AstrobeeRunner):
            def iteration_finished(self, stats, times=times):
                super().iteration_finished(stats)
                times.append((stats.collection_time, stats.learn_time))

        # rsl-rl prints the networks and its git bookkeeping; only the measurements belong in the output.
        with (
            torch_threads(threads),
            tempfile.TemporaryDirectory() as tmp,
            contextlib.redirect_stdout(io.StringIO()),
        ):
            vec = AstrobeeVecEnv(cfg.env, cfg.num_envs, seed=cfg.seed, curriculum=cfg.curriculum)
            runner = Timed(vec, cfg, Path(tmp), "bench")
            runner.learn(cfg.iterations)
            vec.close()
        collect, update = np.array(times[1:]).T  # drop the warm-up iteration
        steps = cfg.num_envs * cfg.num_steps_per_env
        print(
            f"torch threads {threads}: collection {steps / collect.mean():,.0f} steps/s "
            f"({collect.mean():.2f} s/it, {steps / collect.mean() / env_rate:.2f} of bare env), "
            f"update {steps / update.mean():,.0f} steps/s ({update.mean():.2f} s/it), "
            f"overall {steps / (collect + update).mean():,.0f} steps/s"
        )
    return 0
