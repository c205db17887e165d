"""What ``neuroflyer.workers`` and ``neuroflyer.ray_units`` share: the plan of where units run, its error, the
in-order delivery of results and the naming of a failed unit. Both import this module; neither imports the
other at import time (``workers.run_units`` reaches ``ray_units`` only for a plan with ``ray`` set).

A Ray address is checked by its syntax when the plan is made: ``""`` or ``"local"`` (a local cluster),
``"auto"`` (the cluster ``ray start`` left on this machine, or ``$RAY_ADDRESS``), or ``[ray://]HOST:PORT`` with
HOST a name, an IPv4 address or a bracketed IPv6 address and PORT 1 to 65535.
"""

from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass

from neuroflyer.errors import NeuroflyerError

LOCAL = ("", "local")
"""``WorkerPlan.ray`` values that start a local cluster."""
AUTO = "auto"
"""``WorkerPlan.ray`` value that joins the cluster Ray finds on its own."""

_LABEL = r"[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
_ADDRESS = re.compile(
    rf"(?:ray://)?(?P<host>{_LABEL}(?:\.{_LABEL})*|\[[0-9A-Fa-f:.]+\]):(?P<port>[0-9]{{1,5}})"
)


class WorkersError(NeuroflyerError, ValueError):
    """A plan that cannot run (no workers, a bad or unreachable Ray address, Ray not installed)."""


class WorkerLost(NeuroflyerError, RuntimeError):
    """A worker process (or a Ray task's worker) ended while it ran a unit (killed from outside, out of memory)."""


def ray_host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``[ray://]HOST:PORT`` address; None for a local cluster or ``auto``.

    Raises:
        WorkersError: anything else, in one line naming the accepted forms.
    """
    if address in LOCAL or address == AUTO:
        return None
    match = _ADDRESS.fullmatch(address)
    port = int(match["port"]) if match else 0
    if not 1 <= port <= 65535:
        raise WorkersError(
            f"Ray address {address!r} is none: give HOST:PORT (a running cluster's GCS, as 'ray start "
            "--head' prints it), ray://HOST:PORT, auto, or no address for a local cluster"
        )
    return match["host"].strip("[]"), port


@dataclass(frozen=True)
class WorkerPlan:
    """Where ``run_units`` runs its units."""

    workers: int = 1
    """Worker processes; 1 runs the units here, serially, with no pool. On Ray: the CPUs of the local cluster
    it starts (a joined cluster's own CPUs bound how many units run at once)."""
    ray: str | None = None
    """None: no Ray. ``""`` or ``"local"``: start a local Ray cluster of ``workers`` CPUs for the run and shut
    it down after. ``"auto"`` or ``[ray://]HOST:PORT``: the running Ray cluster to join (module docstring)."""

    def __post_init__(self):
        if self.workers < 1:
            raise WorkersError(f"workers must be at least 1, not {self.workers}")
        if self.ray is not None:
            ray_host_port(self.ray)


def name_unit(exc: BaseException, unit, index: int, total: int) -> BaseException:
    """``exc`` with ``unit {index + 1} of {total} ({unit})`` before its message (where its first argument is
    text, as for every error of the project); its type and attributes stay."""
    prefix = f"unit {index + 1} of {total} ({_short(unit)})"
    if exc.args and isinstance(exc.args[0], str):
        exc.args = (f"{prefix}: {exc.args[0]}", *exc.args[1:])
    elif not exc.args:
        exc.args = (prefix,)
    return exc


def _short(unit, limit: int = 120) -> str:
    text = str(unit)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class Ordered:
    """Results that arrive in any order, handed to ``on_result`` in the units' order."""

    def __init__(self, total: int, on_result, progress):
        self.total, self.on_result, self.progress = total, on_result, progress
        self.results: list = [None] * total
        self.arrived: set[int] = set()
        self.delivered = 0

    def add(self, index: int, result) -> None:
        self.results[index] = result
        self.arrived.add(index)
        if self.progress is not None:
            self.progress(len(self.arrived), self.total)
        while self.delivered in self.arrived:
            if self.on_result is not None:
                self.on_result(self.delivered, self.results[self.delivered])
            self.delivered += 1


def one_thread_each() -> None:
    """One intra-op thread for torch (already imported in a forked worker) and for OpenMP in what the worker
    starts, so N workers use N cores."""
    os.environ["OMP_NUM_THREADS"] = "1"
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
