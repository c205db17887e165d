"""``neuroflyer eval --stress``: the stress suite (``neuroflyer.envs.stress``) flown by the chosen backends and
rendered: ``stress.json`` holds every row's statistics and episodes, ``stress.md`` the table.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuroflyer import atomic
from neuroflyer.envs import EnvConfig
from neuroflyer.envs.stress import run_suite
from neuroflyer.netx.run_config import LavaOptions
from neuroflyer.workers import WorkerPlan


def fly_suite(
    backends: list[str],
    seeds: list[int],
    tasks: tuple[str, ...] = ("undock", "random"),
    policy=None,
    net=None,
    steps_per_control: int | None = None,
    progress=print,
    episode_length: int | None = None,
    workers: WorkerPlan | None = None,
    lava: LavaOptions | None = None,
) -> dict:
    """The suite flown by ``backends`` (the torch checkpoint ``policy``, the netx file ``net``; None: shipped).

    ``lava`` (``netx.run_config.LavaOptions``; None: the defaults) go to every flight
    (``processes.backends.fly_episodes``: the Lava backends fly them on themselves; the emulator takes the input
    path).

    With ``workers`` (``neuroflyer.workers``) every flight is flown first on them, a Lava backend's one unit
    per seed, a batched backend's whole seed list one unit (one batch, as serially), then the rows are built
    from them in the serial order; a progress bar counts the units meanwhile."""

    options = LavaOptions() if lava is None else lava

    def fly_case(backend, env_cfg, case_seeds):
        unit = StressUnit(backend, env_cfg, list(case_seeds), policy, net, steps_per_control, options)
        return fly_stress_unit(unit)

    if workers is not None and (workers.workers > 1 or workers.ray is not None):
        fly_case = _flown_on(
            workers, backends, seeds, tasks, policy, net, steps_per_control, episode_length, options
        )
    result = run_suite(fly_case, backends, seeds, tasks, progress=progress, episode_length=episode_length)
    return {
        **result,
        "steps_per_control": steps_per_control,
        "policy": str(policy) if policy else None,
        "net": str(net) if net else None,
    }


@dataclass
class StressUnit:
    """One flight of the suite: one backend's episodes of one row and task."""

    backend: str
    env_cfg: EnvConfig
    seeds: list[int]
    policy: Path | None
    net: Path | None
    steps_per_control: int | None
    lava: LavaOptions = field(default_factory=LavaOptions)
    """``fly_suite``'s Lava run options."""

    def __str__(self) -> str:
        return f"{self.backend} {self.env_cfg.task.name} seeds {self.seeds[0]}-{self.seeds[-1]}"


def fly_stress_unit(unit: StressUnit) -> list:
    """The unit's episodes, with one torch thread whatever ``--workers`` (``flights.fly_unit`` says why)."""
    from neuroflyer.models.threads import torch_threads
    from neuroflyer.processes.backends import fly_episodes

    path = unit.policy if unit.backend == "torch" else unit.net
    with torch_threads(1):
        return fly_episodes(unit.backend, unit.env_cfg, unit.seeds, path, unit.steps_per_control, unit.lava)


def _flown_on(plan, backends, seeds, tasks, policy, net, k, episode_length, options):
    """A ``fly_case`` handing back, call by call, the flights ``run_units`` flew beforehand on ``plan``."""
    import sys
    from collections import deque

    from tqdm import tqdm

    from neuroflyer.envs.stress import suite_flights
    from neuroflyer.processes.backends import BATCHED_BACKENDS
    from neuroflyer.workers import run_units

    flights = suite_flights(backends, tasks, episode_length=episode_length)
    units, owner = [], []
    for i, (backend, env_cfg) in enumerate(flights):
        split = [list(seeds)] if backend in BATCHED_BACKENDS else [[s] for s in seeds]
        units += [StressUnit(backend, env_cfg, part, policy, net, k, options) for part in split]
        owner += [i] * len(split)
    flown = [[] for _ in flights]
    with tqdm(total=len(units), unit="flight", file=sys.stderr, desc="stress suite") as bar:
        run_units(
            fly_stress_unit,
            units,
            plan,
            on_result=lambda j, episodes: flown[owner[j]].extend(episodes),
            progress=lambda done, total: bar.update(done - bar.n),
        )
    queue = deque(zip(flights, flown, strict=True))

    def fly_case(backend, env_cfg, case_seeds):
        (want_backend, want_cfg), episodes = queue.popleft()
        assert (backend, env_cfg) == (want_backend, want_cfg), "the suite's flights came out of order"
        return episodes

    return fly_case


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
        "every row and backend). Success: within 2 cm and 1 degree at the end of the 20 s episode. Figure: the "
        "least success the suite requires over all episodes of the row (nominal, ANN: also random-goal "
        "medians of at most 0.05 cm and 0.02 deg)."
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


def run_from_args(
    args, backends: list[str], seeds: list[int], tasks: list[str], workers=None, lava=None
) -> int:
    """``neuroflyer eval --stress``: the suite for the chosen backends, written into ``--out``."""
    import sys

    from neuroflyer.apps.condition_flags import ConditionError, check_steps_per_control, conditions_from_args

    given = sorted(conditions_from_args(args))
    if given:
        raise ConditionError(f"--stress sets every row's conditions itself; leave out {', '.join(given)}")
    k = check_steps_per_control(getattr(args, "steps_per_control", None), backends, args.net)
    result = fly_suite(
        backends,
        seeds,
        tuple(tasks),
        policy=args.policy,
        net=args.net,
        steps_per_control=k,
        workers=workers,
        lava=lava,
    )
    json_path, md_path = write(result, args.out)
    print(md_path.read_text())
    print(f"wrote {json_path} and {md_path}", file=sys.stderr)
    if args.publish is not None:
        target = Path(args.publish) / "stress.md"
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic.write_text(target, markdown(result))
        print(f"published {target}", file=sys.stderr)
    return 0
