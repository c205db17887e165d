"""The ideal robot's flights the conditions must leave as they were, and the record of them before conditions.

``tests/envs/data/ideal_robot_before_conditions.npz`` holds these flights as the environment computed them
before the flight conditions existed (commit cc2bff4): regenerate it by running this file with that commit's
package on ``sys.path`` first (``python tests/envs/ideal_robot_flights.py OUT.npz``).

The comparison allows float rounding, which differs between x86-64 machines (MuJoCo's vector code paths), and
nothing else: float entries agree to ``RTOL`` relative and ``ATOL`` absolute, flags exactly.
"""

from __future__ import annotations

import numpy as np

RECORD = "ideal_robot_before_conditions.npz"
RTOL = 1e-9
"""Relative tolerance of the float entries."""
ATOL = 1e-12
"""Absolute tolerance (m, rad, m/s, unit-scaled observations) for entries that cross zero."""
EVERY = 10
"""Control steps between two recorded rows (the last step always recorded)."""
ENV_FIELDS = ("obs", "reward", "qpos", "qvel")
FLY_FIELDS = ("position_error_m", "orientation_error_deg", "observation", "action", "qpos")


def open_loop(cfg, steps: int = 250) -> dict[str, np.ndarray]:
    """Open-loop random actions (some beyond the limits) on 8 robots, through auto-resets."""
    from neuroflyer.envs import AstrobeeEnv

    env = AstrobeeEnv(cfg, num_envs=8, seed=3)
    rows = {name: [] for name in ENV_FIELDS}
    flags = {"terminated": [], "truncated": []}
    first = env.reset()
    rng = np.random.default_rng(7)
    for t in range(steps):
        r = env.step(rng.uniform(-1.2, 1.2, (8, 6)))
        flags["terminated"].append(r.terminated.copy())
        flags["truncated"].append(r.truncated.copy())
        if t % EVERY == 0 or t == steps - 1:
            for name, value in zip(ENV_FIELDS, (r.obs, r.reward, env.qpos, env.qvel), strict=True):
                rows[name].append(np.array(value, dtype=np.float64))
    env.close()
    return {
        "first_obs": first,
        **{k: np.array(v) for k, v in rows.items()},
        **{k: np.array(v) for k, v in flags.items()},
    }


def pd_flights(cfg) -> dict[str, np.ndarray]:
    """The PD law flown through the episode contract on three held-out seeds."""
    from neuroflyer.envs.episode import fly
    from neuroflyer.models.pd import PDController

    out: dict[str, list] = {name: [] for name in (*FLY_FIELDS, "failed")}
    for e in fly(PDController(cfg), cfg, [100000, 100001, 100002]):
        keep = np.r_[0 : len(e.steps) : EVERY, len(e.steps) - 1]
        for name in FLY_FIELDS:
            out[name].append(np.asarray(e.steps[name], dtype=np.float64)[keep])
        out["failed"].append(np.asarray(e.steps["failed"]))
    return {k: np.array(v) for k, v in out.items()}


def flights(**overrides) -> dict[str, np.ndarray]:
    """Every recorded array, keyed ``<flight>/<field>``: the default and the randomised environment open loop,
    the PD undock and random goals; ``overrides`` are ``EnvConfig`` fields given to each."""
    from neuroflyer.envs import EnvConfig, RandomizationConfig, eval_env_config

    randomized = RandomizationConfig(enabled=True)
    groups = {
        "default": open_loop(EnvConfig(**overrides)),
        "randomized": open_loop(EnvConfig(randomization=randomized, **overrides)),
        "pd_undock": pd_flights(eval_env_config("undock", **overrides)),
        "pd_random": pd_flights(eval_env_config("random", **overrides)),
    }
    return {f"{group}/{name}": value for group, arrays in groups.items() for name, value in arrays.items()}


if __name__ == "__main__":
    import sys

    np.savez_compressed(sys.argv[1], **flights())
