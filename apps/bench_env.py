"""``neuroflyer bench env``: control steps per second of the environment against raw ``mujoco.rollout``.

The baseline steps the same per-robot models with zero control and nothing else; the environment adds
observations, rewards, terminations and resets. Their ratio says how much the MDP code costs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from neuroflyer.apps import bounds


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--num-envs",
        type=bounds.numbers(bounds.ROBOTS),
        default="1024,4096",
        help="comma-separated robot counts",
    )
    parser.add_argument(
        "--steps", type=bounds.CONTROL_STEPS, default=100, help="control steps per measurement"
    )
    parser.add_argument("--repeats", type=bounds.REPEATS, default=5, help="best of this many measurements")


def _best_rates(fns, n_envs: int, steps: int, repeats: int) -> list[float]:
    """Best control steps/s of each function; their measurements alternate, so a slow spell of this shared
    machine hits the baseline and the environment alike instead of skewing their ratio."""
    for fn in fns:
        fn()  # warm up thread pools and caches
    best = [np.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(steps):
                fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return [n_envs * steps / b for b in best]


def run(args: argparse.Namespace) -> int:
    from mujoco import rollout

    from neuroflyer.envs import ACTION_DIM, AstrobeeEnv, EnvConfig, RandomizationConfig

    print(
        f"{'robots':>7} {'raw rollout':>14} {'environment':>14} {'ratio':>6}   (control steps/s, best of "
        f"{args.repeats} x {args.steps})"
    )
    for n in (int(v) for v in args.num_envs.split(",")):
        env = AstrobeeEnv(EnvConfig(randomization=RandomizationConfig(enabled=True)), num_envs=n, seed=0)
        state = env._state.copy()
        out = np.zeros_like(env._state_out)
        ctrl = np.zeros_like(env._ctrl)
        pool = env._rollout

        step_raw = pool.rollout if pool is not None else rollout.rollout
        kw = dict(skip_checks=True, nstep=env.cfg.decimation, state=out)

        def raw(env=env, state=state, out=out, ctrl=ctrl, step_raw=step_raw, kw=kw):
            step_raw(env.models, env._datas, state, ctrl, **kw)
            state[:] = out[:, -1]

        action = np.zeros((n, ACTION_DIM))
        raw_rate, env_rate = _best_rates(
            [raw, lambda env=env, action=action: env.step(action)], n, args.steps, args.repeats
        )
        print(f"{n:7d} {raw_rate:14,.0f} {env_rate:14,.0f} {env_rate / raw_rate:6.2f}")
        env.close()
    return 0
