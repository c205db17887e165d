"""``neuroflyer eval --stress``: the stress suite (``neuroflyer.envs.stress``) flown by the chosen backends and
rendered: ``stress.json`` holds every row's statistics and episodes, ``stress.md`` the table.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from neuroflyer import atomic
from neuroflyer.envs.stress import run_suite


def fly_suite(
    backends: list[str],
    seeds: list[int],
    tasks: tuple[str, ...] = ("undock", "random"),
    policy=None,
    net=None,
    steps_per_control: int | None = None,
    progress=print,
    episode_length: int | None = None,
) -> dict:
    """The suite flown by ``backends`` (the torch checkpoint ``policy``, the netx file ``net``; None: shipped)."""
    from neuroflyer.processes.backends import fly_episodes

    def fly_case(backend, env_cfg, case_seeds):
        path = policy if backend == "torch" else net
        return fly_episodes(backend, env_cfg, case_seeds, path, steps_per_control)

    result = run_suite(fly_case, backends, seeds, tasks, progress=progress, episode_length=episode_length)
    return {
        **result,
        "steps_per_control": steps_per_control,
        "policy": str(policy) if policy else None,
        "net": str(net) if net else None,
    }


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


def run_from_args(args, backends: list[str], seeds: list[int], tasks: list[str]) -> int:
    """``neuroflyer eval --stress``: the suite for the chosen backends, written into ``--out``."""
    import sys

    from neuroflyer.apps.condition_flags import ConditionError, check_steps_per_control, conditions_from_args

    given = sorted(conditions_from_args(args))
    if given:
        raise ConditionError(f"--stress sets every row's conditions itself; leave out {', '.join(given)}")
    k = check_steps_per_control(getattr(args, "steps_per_control", None), backends, args.net)
    result = fly_suite(backends, seeds, tuple(tasks), policy=args.policy, net=args.net, steps_per_control=k)
    json_path, md_path = write(result, args.out)
    print(md_path.read_text())
    print(f"wrote {json_path} and {md_path}", file=sys.stderr)
    if args.publish is not None:
        target = Path(args.publish) / "stress.md"
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic.write_text(target, markdown(result))
        print(f"published {target}", file=sys.stderr)
    return 0
