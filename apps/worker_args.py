"""``--workers N`` and ``--ray [ADDRESS]``: where ``eval`` (``--stress`` included), ``sweep`` and ``demo`` fly
their units (``neuroflyer.workers``). Loihi 2 has one board here, so a run with the ``loihi2`` backend stays
serial and ``--workers`` above 1 or ``--ray`` is refused for it."""

from __future__ import annotations

import argparse

from neuroflyer.apps import bounds
from neuroflyer.errors import NeuroflyerError
from neuroflyer.workers import WorkerPlan, default_workers


class WorkerArgsError(NeuroflyerError, ValueError):
    """``--workers`` or ``--ray`` asked for what cannot run."""


def add_worker_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("workers (results identical to a serial run, in the same order)")
    g.add_argument(
        "--workers",
        type=bounds.WORKERS,
        default=None,
        help=f"worker processes flying independent units at once (default: the CPUs this process may use, "
        f"{default_workers()} here; 1: serial, in this process)",
    )
    g.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run the units as Ray tasks: join the Ray cluster at ADDRESS (HOST:PORT, ray://HOST:PORT or auto), "
        "or with no address start a local one of --workers CPUs (Ray is optional: pip install ray)",
    )


def plan_from_args(args: argparse.Namespace, backends: list[str] = ()) -> WorkerPlan:
    """The ``WorkerPlan`` of ``--workers`` and ``--ray``; ``backends`` are the run's (``loihi2`` stays serial)."""
    workers = args.workers
    if "loihi2" in backends:
        if (workers or 1) > 1 or args.ray is not None:
            raise WorkerArgsError(
                "the loihi2 backend flies on the one board here, one episode at a time: leave out --workers "
                "and --ray (or give --workers 1)"
            )
        return WorkerPlan()
    plan = WorkerPlan(workers=workers or default_workers(), ray=args.ray)  # the address's syntax checked
    if plan.ray is not None:
        from neuroflyer.ray_units import check_reachable, require_ray

        require_ray()  # a missing Ray, or a cluster that is not there, is refused before anything is written
        check_reachable(plan.ray)
    return plan
