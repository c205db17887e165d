"""``neuroflyer study``: the paper's spread over training seeds.

For each training seed: train with the shipped training command, convert as the shipped SDNN is made (``finetune``
with its defaults: the ``ASTROBEE`` conversion, then the DAgger stage), evaluate on
held-out goals (Table I) and fly the stress suite; the shipped policy and SDNN are evaluated beside them on the
same goals. ``DIR/study.md`` then gives Table I and the stress table as mean ± SD over the training seeds, each
seed's medians, and the shipped files' row (``neuroflyer.apps.report.study_report``).

Every (seed, stage) is a unit (``neuroflyer.apps.study_units``) run as its own ``neuroflyer`` command, on the
workers (``--workers``) or as Ray tasks (``--ray``); stages run in waves (every training, then every conversion,
then the evaluations), so a wave's units run side by side. Run the same command again to resume: finished units
are skipped, a stopped training resumes from its last checkpoint, a stopped evaluation keeps its episodes.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

from neuroflyer.apps import bounds

DEFAULT_SEEDS = "1,2,3,4,5,6,7,8"
"""The training seeds a study runs unless told: the eight the published study (docs/study) is over."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--train-seeds",
        type=bounds.numbers(bounds.SEED),
        default=DEFAULT_SEEDS,
        help=f"comma-separated training seeds (default {DEFAULT_SEEDS})",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/study"), help="study folder (default out/study)"
    )
    parser.add_argument(
        "--eval-seeds", type=bounds.EPISODES, default=100, help="held-out goals per task (default 100)"
    )
    parser.add_argument(
        "--stress-seeds",
        type=bounds.EPISODES,
        default=100,
        help="episodes per task and stress row (default 100)",
    )
    parser.add_argument(
        "--seed-offset",
        type=bounds.FIRST_SEED,
        default=100_000,
        help="first held-out goal seed (default 100000; training and calibration never draw these)",
    )
    parser.add_argument(
        "--num-envs", type=bounds.ROBOTS, default=1024, help="robots in training (default 1024, as shipped)"
    )
    parser.add_argument(
        "--iterations", type=bounds.ITERATIONS, default=800, help="PPO iterations (default 800, as shipped)"
    )
    parser.add_argument("--no-shipped", action="store_true", help="leave out the shipped files' row")
    parser.add_argument(
        "--report-only", action="store_true", help="write the report from the finished units; run nothing"
    )
    parser.add_argument("--publish", type=Path, default=None, help="also copy study.md and its figure to DIR")
    from neuroflyer.apps.worker_args import add_worker_args

    add_worker_args(parser)


def run(args: argparse.Namespace) -> int:
    from neuroflyer.apps.report import study_report
    from neuroflyer.apps.study_units import SHIPPED, STAGES, StudyError, StudySettings, is_done, units_of
    from neuroflyer.apps.worker_args import plan_from_args
    from neuroflyer.folder_lock import lock_folder
    from neuroflyer.paths import check_output

    seeds = [s.strip() for s in args.train_seeds.split(",") if s.strip()]
    seeds = [str(int(s)) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise StudyError(f"--train-seeds {args.train_seeds} names a seed twice")
    _outside_package_data(args.out, "--out")
    out = check_output(args.out, "--out", folder=True)
    if args.publish is not None:
        _outside_package_data(args.publish, "--publish")
        check_output(args.publish, "--publish", folder=True)
    plan = plan_from_args(args)
    out.mkdir(parents=True, exist_ok=True)
    lock_folder(out, "study folder (--out)")  # one study per folder; each unit locks its own subfolder too
    threads = max(1, bounds.cpus() // plan.workers) if plan.ray is None else 1
    settings = StudySettings(
        out=out.absolute(),  # the units may run with another working folder (a Ray worker)
        num_envs=args.num_envs,
        iterations=args.iterations,
        eval_seeds=args.eval_seeds,
        stress_seeds=args.stress_seeds,
        seed_offset=args.seed_offset,
        threads=threads,
    )
    labels = [*seeds, *([] if args.no_shipped else [SHIPPED])]
    units = {label: units_of(settings, label) for label in labels}
    todo = []
    for seed_units in units.values():
        # is_done refuses another study's folder up front; a unit after one that runs runs too (its inputs
        # may change), unless its inputs come out as they were (checked again before its wave).
        stale = [not is_done(u) for u in seed_units]
        todo += [u for i, u in enumerate(seed_units) if any(stale[: i + 1])]
    if not args.report_only:
        print(
            f"study of training seeds {','.join(seeds)} in {out}: {len(todo)} of "
            f"{sum(map(len, units.values()))} units to run ({_describe(plan)}); each unit's output: "
            "<seed folder>/logs/<stage>.log",
            file=sys.stderr,
        )
        for stage in STAGES:
            wave = [u for u in todo if u.stage == stage and not is_done(u)]
            if wave:
                _run_wave(wave, plan)
    result = study_report.collect(out, seeds, with_shipped=not args.no_shipped)
    paths = study_report.write(result, out)
    print(paths[0].read_text())
    print(f"wrote {', '.join(str(p) for p in paths)}", file=sys.stderr)
    if args.publish is not None:
        published = study_report.write(result, args.publish, json_too=False)
        print(f"published {', '.join(str(p) for p in published)}", file=sys.stderr)
    return 0


def _outside_package_data(path: Path, what: str) -> None:
    """A study never writes into the installed package's data (it has no ``--allow-package-data``)."""
    import os

    from neuroflyer.paths import OutputPathError, package_data_dir

    data, real = package_data_dir(), Path(os.path.realpath(path))
    if data is not None and (real == data or real.is_relative_to(data)):
        raise OutputPathError(
            f"{what} {path} lies in the installed package's data ({data}); a study never writes there: give a "
            "folder of your own"
        )


def _describe(plan) -> str:
    if plan.ray is not None:
        return f"as Ray tasks on {'a local cluster' if plan.ray in ('', 'local') else plan.ray}"
    return f"{plan.workers} at a time" if plan.workers > 1 else "one at a time, here"


def _run_wave(wave: list, plan) -> None:
    """The units of one stage, side by side; a line per unit finished and, every minute, each log's last line."""
    from neuroflyer.apps.study_units import last_line, run_unit
    from neuroflyer.workers import run_units

    t0 = time.perf_counter()
    finished: set[int] = set()
    stop = threading.Event()

    def report(i: int, result: dict) -> None:
        finished.add(i)
        print(f"  {result['unit']}: done in {result['seconds'] / 60:.1f} min", file=sys.stderr, flush=True)

    def heartbeat() -> None:
        while not stop.wait(60.0):
            for i, unit in enumerate(wave):
                if i not in finished and unit.log.is_file() and time.time() - unit.log.stat().st_mtime < 120:
                    print(f"  {unit.name}: {last_line(unit.log)}", file=sys.stderr, flush=True)

    print(f"{wave[0].stage}: {len(wave)} unit(s)", file=sys.stderr, flush=True)
    beat = threading.Thread(target=heartbeat, daemon=True)
    beat.start()
    try:
        run_units(run_unit, wave, plan, on_result=report)
    finally:
        stop.set()
    print(
        f"{wave[0].stage}: {len(wave)} unit(s) in {(time.perf_counter() - t0) / 60:.1f} min", file=sys.stderr
    )
