"""The stress suite of ``neuroflyer eval --stress``: the policy under flight-realistic conditions.

Rows: the nominal robot; each condition alone at its strength (the figures' strengths of issue 11) and at
twice it; then the six figure conditions at once. ``stress.json`` holds every row's statistics and episodes,
``stress.md`` the table. Every backend flies every row over the same seeds (and so the same goals and the same
noise and initial-velocity draws); the undock flies once per seed too, since its conditions are random.

"Twice" doubles what departs from the ideal robot: a delay of 4, noise of 1 cm and 1 degree, a 0.2 s lag, the
flight unit's centre-of-mass offset doubled, initial speeds up to 0.1, thrust x 0.6 (0.8 is Astrobee's nominal
2500 RPM mode against the simulated 2800), mass and inertia x 1.4.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuroflyer import atomic
from neuroflyer.envs.robot import ISS_COM_OFFSET_M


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
    """One of issue 11's figure conditions (joins the combined row)."""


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
    """Issue 11's figure for the row: the least success rate over the undock and the random goals."""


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
"""Issue 11's figure at nominal conditions: medians of the random goals' final errors at most these (ANN)."""


# ------------------------------------------------------------------------------------------------ flying
def fly_case(
    backend: str,
    task: str,
    case: Case,
    seeds: list[int],
    policy=None,
    net=None,
    steps_per_control=None,
    episode_length: int | None = None,
):
    """Episodes of one backend on one task under one case (the episode contract's ``fly`` or the Lava loop)."""
    from neuroflyer.apps.backends import BATCHED_BACKENDS
    from neuroflyer.envs import eval_env_config, fly

    env_cfg = eval_env_config(task, episode_length=episode_length, **case.overrides)
    if backend in BATCHED_BACKENDS:
        return fly(_controller(backend, len(seeds), env_cfg, policy, net, steps_per_control), env_cfg, seeds)
    from neuroflyer.apps.closed_loop import fly_lava_episodes

    return fly_lava_episodes(backend, net, env_cfg, seeds, steps_per_control=steps_per_control)


def _controller(backend, batch, env_cfg, policy, net, steps_per_control):
    from neuroflyer.apps.controllers import EmulatorController, make_controller
    from neuroflyer.models.shipped import DEFAULT_NET

    if backend == "emulator":
        return EmulatorController(net or DEFAULT_NET, batch, steps_per_control)
    return make_controller(backend, policy if backend == "torch" else net, batch, env_cfg)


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
    backends: list[str],
    seeds: list[int],
    tasks: tuple[str, ...] = ("undock", "random"),
    cases: list[Case] | None = None,
    policy=None,
    net=None,
    steps_per_control: int | None = None,
    progress=print,
    episode_length: int | None = None,
) -> dict:
    """Fly the suite; returns what ``stress.json`` holds (``episode_length``: shorter episodes, for tests)."""
    cases = cases if cases is not None else suite()
    rows = []
    for case in cases:
        for backend in backends:
            row = {"case": case.name, "title": case.title, "backend": backend, "tasks": {}}
            everything = []
            t0 = time.perf_counter()
            for task in tasks:
                episodes = fly_case(
                    backend, task, case, seeds, policy, net, steps_per_control, episode_length
                )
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
        "steps_per_control": steps_per_control,
        "policy": str(policy) if policy else None,
        "net": str(net) if net else None,
        "rows": rows,
    }


def figure_check(case: Case, row: dict) -> dict | None:
    """Whether a row meets issue 11's figure for it (None where the issue sets none)."""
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


# ------------------------------------------------------------------------------------------------ the table
def markdown(result: dict) -> str:
    """One line per (case, backend): success per task and overall, the random goals' median final errors."""
    tasks = result["tasks"]
    head = ["condition", "backend", *[f"success {t}" for t in tasks], "success all"]
    head += ["median final (random)" if "random" in tasks else f"median final ({tasks[0]})", "figure"]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---", "---"] + ["---:"] * (len(head) - 3) + ["---"]) + "|",
    ]
    median_task = "random" if "random" in tasks else tasks[0]
    for row in result["rows"]:
        cells = [row["title"], row["backend"]]
        cells += [f"{100 * row['tasks'][t]['success_rate']:.0f} %" for t in tasks]
        cells.append(f"{100 * row['all']['success_rate']:.1f} %")
        s = row["tasks"][median_task]
        cells.append(
            f"{_num(100 * s['final_position_m']['median'])} cm, {_num(s['final_orientation_deg']['median'])} deg"
        )
        fig = row["figure"]
        cells.append(
            ""
            if fig is None
            else f"{'met' if fig['met'] else 'MISSED'} (>= {100 * fig['least_success']:.0f} %)"
        )
        lines.append("| " + " | ".join(cells) + " |")
    n = len(result["seeds"])
    first, last = result["seeds"][0], result["seeds"][-1]
    note = (
        f"\n{n} episodes per task and row, seeds {first}-{last} (the same goals, noise and initial velocities in "
        "every row and backend). Success: within 2 cm and 1 degree at the end of the 20 s episode. Figure: issue "
        "11's least success over all episodes of the row (nominal, ANN: also random-goal medians of at most "
        "0.05 cm and 0.02 deg)."
    )
    if result.get("steps_per_control"):
        note += f" SDNN backends flown with K = {result['steps_per_control']} Lava steps per control step."
    return "\n".join(lines) + "\n" + note + "\n"


def _num(x: float) -> str:
    return f"{x:.3f}" if x == 0 or abs(x) >= 0.001 else f"{x:.1e}"


def write(result: dict, out: Path) -> tuple[Path, Path]:
    """``out/stress.json`` and ``out/stress.md``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    json_path, md_path = out / "stress.json", out / "stress.md"
    atomic.write_text(json_path, json.dumps(result, indent=2, default=_jsonable))
    atomic.write_text(md_path, markdown(result))
    return json_path, md_path


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def run_from_args(args, backends: list[str], seeds: list[int], tasks: list[str]) -> int:
    """``neuroflyer eval --stress``: the suite for the chosen backends, written into ``--out``."""
    import sys

    from neuroflyer.apps.conditions import ConditionError, check_steps_per_control, conditions_from_args

    given = sorted(conditions_from_args(args))
    if given:
        raise ConditionError(f"--stress sets every row's conditions itself; leave out {', '.join(given)}")
    k = check_steps_per_control(getattr(args, "steps_per_control", None), backends, args.net)
    result = run_suite(backends, seeds, tuple(tasks), policy=args.policy, net=args.net, steps_per_control=k)
    json_path, md_path = write(result, args.out)
    print(md_path.read_text())
    print(f"wrote {json_path} and {md_path}", file=sys.stderr)
    return 0
