"""The stress suite: the policy under flight-realistic conditions, one row per condition, for any backend.

Rows: the nominal robot; each condition alone at its figure strength (the strength the robot must hold) and at
twice it; then the six figure conditions at once. Every backend flies every row over the same seeds (and so the
same goals and the same noise and initial-velocity draws); the undock flies once per seed too, since its
conditions are random. Who flies is the caller's: ``run_suite`` takes a ``fly_case(backend, env_cfg, seeds)``
(``neuroflyer.processes.backends.fly_episodes`` flies every backend; ``neuroflyer eval --stress`` renders the
result as stress.json and stress.md).

"Twice" doubles what departs from the ideal robot: a delay of 4, noise of 1 cm and 1 degree, a 0.2 s lag, the
flight unit's centre-of-mass offset doubled, initial speeds up to 0.1, thrust x 0.6 (0.8 is Astrobee's nominal
2500 RPM mode against the simulated 2800), mass and inertia x 1.4.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.episode import Episode, eval_env_config
from neuroflyer.envs.robot import ISS_COM_OFFSET_M

FlyCase = Callable[[str, EnvConfig, list[int]], list[Episode]]
"""``(backend, env_cfg, seeds) -> episodes``: one backend's episodes under one row's conditions."""


@dataclass(frozen=True)
class Condition:
    """One condition of the suite: its ``EnvConfig`` fields at the suite's strength and at twice it."""

    key: str
    """Row-name stem (``action_delay``)."""
    titles: tuple[str, str]
    """Words for the table, at the strength and at twice it."""
    strength: dict
    """``EnvConfig`` overrides at the figures' strength."""
    double: dict
    """At twice it."""
    figure: bool = True
    """One of the figure conditions: those the suite requires the robot to hold (they join the combined row)."""


CONDITIONS = (
    Condition(
        "action_delay",
        ("action delay 2 steps", "action delay 4 steps"),
        {"action_delay": 2},
        {"action_delay": 4},
    ),
    Condition(
        "obs_noise",
        ("sensor noise 5 mm, 0.5 deg", "sensor noise 1 cm, 1 deg"),
        {"obs_noise_position": 0.005, "obs_noise_attitude_deg": 0.5},
        {"obs_noise_position": 0.01, "obs_noise_attitude_deg": 1.0},
    ),
    Condition(
        "actuator_tau",
        ("actuator lag 0.1 s", "actuator lag 0.2 s"),
        {"actuator_tau": 0.1},
        {"actuator_tau": 0.2},
    ),
    Condition(
        "com_offset",
        ("CoM offset (3.7, -0.3, -2.5) mm", "CoM offset (7.4, -0.7, -5.1) mm"),
        {"com_offset": ISS_COM_OFFSET_M},
        {"com_offset": tuple(2 * c for c in ISS_COM_OFFSET_M)},
    ),
    Condition(
        "init_velocity",
        ("initial speed <= 0.05 m/s, 0.05 rad/s", "initial speed <= 0.1 m/s, 0.1 rad/s"),
        {"init_lin_vel": 0.05, "init_ang_vel": 0.05},
        {"init_lin_vel": 0.1, "init_ang_vel": 0.1},
    ),
    Condition("thrust", ("thrust x0.8", "thrust x0.6"), {"thrust_scale": 0.8}, {"thrust_scale": 0.6}),
    Condition("mass", ("mass x1.2", "mass x1.4"), {"mass_scale": 1.2}, {"mass_scale": 1.4}, figure=False),
    Condition(
        "inertia",
        ("inertia x1.2", "inertia x1.4"),
        {"inertia_scale": 1.2},
        {"inertia_scale": 1.4},
        figure=False,
    ),
)


@dataclass(frozen=True)
class Case:
    """One row of the suite."""

    name: str
    """Key in stress.json (``nominal``, ``action_delay_x1``, ``combined``, ...)."""
    title: str
    """Words for the table."""
    overrides: dict = field(default_factory=dict)
    """``EnvConfig`` fields of the row."""
    least_success: float | None = None
    """The row's requirement: the least success rate over the undock and the random goals (None: none)."""


def combined_conditions() -> dict:
    """The ``EnvConfig`` overrides of the six figure conditions at once."""
    return {k: v for c in CONDITIONS if c.figure for k, v in c.strength.items()}


def suite() -> list[Case]:
    """The named suite, in table order."""
    cases = [Case("nominal", "nominal", {}, 0.99)]
    for c in CONDITIONS:
        cases.append(Case(f"{c.key}_x1", c.titles[0], dict(c.strength), 0.99 if c.figure else None))
        cases.append(Case(f"{c.key}_x2", c.titles[1], dict(c.double)))
    cases.append(Case("combined", "all six figure conditions at once", combined_conditions(), 0.95))
    return cases


NOMINAL_MEDIAN = {"final_position_m": 0.0005, "final_orientation_deg": 0.02}
"""The requirement at nominal conditions: medians of the random goals' final errors at most these (ANN)."""


def row_stats(episodes) -> dict:
    """Success rate, and mean and median of the final errors, over ``episodes``."""
    pos = np.array([e.final_position_m for e in episodes])
    ang = np.array([e.final_orientation_deg for e in episodes])
    return {
        "num_episodes": len(episodes),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "failed": int(sum(e.failed for e in episodes)),
        "final_position_m": {
            "median": float(np.median(pos)),
            "mean": float(pos.mean()),
            "max": float(pos.max()),
        },
        "final_orientation_deg": {
            "median": float(np.median(ang)),
            "mean": float(ang.mean()),
            "max": float(ang.max()),
        },
    }


def run_suite(
    fly_case: FlyCase,
    backends: list[str],
    seeds: list[int],
    tasks: tuple[str, ...] = ("undock", "random"),
    cases: list[Case] | None = None,
    progress=print,
    episode_length: int | None = None,
) -> dict:
    """Fly the suite with ``fly_case``; returns every row's statistics and episodes (what ``stress.json`` holds).

    ``episode_length``: shorter episodes, for tests.
    """
    cases = cases if cases is not None else suite()
    rows = []
    for case in cases:
        for backend in backends:
            row = {"case": case.name, "title": case.title, "backend": backend, "tasks": {}}
            everything = []
            t0 = time.perf_counter()
            for task in tasks:
                env_cfg = case_env(case, task, episode_length)
                episodes = fly_case(backend, env_cfg, list(seeds))
                everything += episodes
                row["tasks"][task] = {**row_stats(episodes), "episodes": [e.summary() for e in episodes]}
            row["all"] = row_stats(everything)
            row["figure"] = figure_check(case, row)
            row["wall_s"] = time.perf_counter() - t0
            rows.append(row)
            if progress is not None:
                progress(_progress_line(row))
    return {
        "suite": [
            {"name": c.name, "title": c.title, "overrides": c.overrides, "least_success": c.least_success}
            for c in cases
        ],
        "backends": list(backends),
        "tasks": list(tasks),
        "seeds": [int(s) for s in seeds],
        "rows": rows,
    }


def case_env(case: Case, task: str, episode_length: int | None = None) -> EnvConfig:
    """The evaluation settings of one row's task."""
    return eval_env_config(task, episode_length=episode_length, **case.overrides)


def suite_flights(
    backends: list[str],
    tasks: tuple[str, ...] = ("undock", "random"),
    cases: list[Case] | None = None,
    episode_length: int | None = None,
) -> list[tuple[str, EnvConfig]]:
    """``(backend, env_cfg)`` of every ``fly_case`` call ``run_suite`` makes, in its order (to fly them all
    beforehand, on workers, and hand them to ``run_suite`` in turn)."""
    cases = cases if cases is not None else suite()
    return [(b, case_env(c, t, episode_length)) for c in cases for b in backends for t in tasks]


def figure_check(case: Case, row: dict) -> dict | None:
    """Whether a row meets its requirement (None where the suite sets none)."""
    if case.least_success is None:
        return None
    out = {"least_success": case.least_success, "met": row["all"]["success_rate"] >= case.least_success}
    if case.name == "nominal" and row["backend"] in ("torch",) and "random" in row["tasks"]:
        medians = {k: row["tasks"]["random"][k]["median"] for k in NOMINAL_MEDIAN}
        out["median_limits"] = NOMINAL_MEDIAN
        out["met"] = out["met"] and all(medians[k] <= limit for k, limit in NOMINAL_MEDIAN.items())
    return out


def _progress_line(row: dict) -> str:
    parts = [f"{row['backend']:>9} {row['case']:<18}"]
    for task, s in row["tasks"].items():
        parts.append(
            f"{task} {100 * s['success_rate']:5.1f} % ({100 * s['final_position_m']['median']:.3f} cm, "
            f"{s['final_orientation_deg']['median']:.3f} deg)"
        )
    return "  ".join(parts) + f"  {row['wall_s']:.1f} s"
