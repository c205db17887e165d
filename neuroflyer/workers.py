"""Independent units of work flown over worker processes, or as Ray tasks, delivered in the units' order.

``run_units(fn, units, plan)`` computes ``fn(unit)`` for every unit and hands the results back in the units'
order, as soon as every earlier unit is done (``on_result``), so a caller that appends records writes exactly
the file a serial run writes. ``WorkerPlan`` says where: here (1 worker, no pool), in N forked worker
processes on this machine, or as Ray tasks (``neuroflyer.ray_units``).

Stopping: Ctrl-C, SIGTERM and SIGHUP reach the caller, which sends SIGTERM to every worker; a worker turns it
into ``Terminated`` in its own main thread, so a Lava run inside it ends through ``lava_runtime.run_graph``'s
clean-up (model processes stopped, shared memory unlinked), and a worker still alive ``STOP_TIMEOUT_S`` later
is killed. SIGKILL of the caller, which no handler sees, kills the workers by their death signal
(``signals.children_die_with_parent``), and their Lava children by theirs.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import pickle
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from neuroflyer.cpus import available_cpus
from neuroflyer.ray_units import run_ray_units
from neuroflyer.signals import Terminated, children_die_with_parent, deferred
from neuroflyer.worker_plan import (  # re-exported: the workers' public names
    Ordered,
    WorkerLost,
    WorkerPlan,
    WorkersError,
    name_unit,
    one_thread_each,
)

__all__ = [
    "STOP_TIMEOUT_S",
    "Ordered",
    "UnitError",
    "WorkerLost",
    "WorkerPlan",
    "WorkersError",
    "default_workers",
    "name_unit",
    "one_thread_each",
    "run_units",
]

STOP_TIMEOUT_S = 20.0
"""How long a worker gets, after SIGTERM, to end its Lava run (which may take ``lava_runtime``'s own stop and
end timeouts) before it is killed."""


class UnitError(RuntimeError):
    """A unit's exception that could not be carried back from its worker as itself (it does not pickle)."""


def default_workers() -> int:
    """The CPUs this process may use (its affinity mask): one worker each."""
    return available_cpus()


def run_units(
    fn: Callable[[Any], Any],
    units: Sequence,
    plan: WorkerPlan,
    *,
    on_result: Callable[[int, Any], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list:
    """``fn(unit)`` for every unit; the results in the units' order.

    Args:
        fn: a module-level function (Ray pickles it by reference; the workers inherit it by fork).
        units: picklable; each is named by ``str(unit)`` in an error.
        plan: where to run them (``WorkerPlan``); more workers than units start only one per unit.
        on_result: ``on_result(index, result)``, in the units' order, as soon as unit ``index`` and every unit
            before it are done (the caller's file order is the serial one; ``--resume`` drops the units
            already in the file before calling).
        progress: ``progress(done, total)`` each time a unit finishes (``done`` counts finished units in any
            order, so it may run ahead of ``on_result``).

    Raises:
        The first failed unit's exception (by unit order, the one a serial run raises), its message prefixed
        with the unit's name, once every unit before it was delivered; the units after it are cancelled (the
        running ones stopped). On 1 worker it is raised as ``fn`` raised it. ``WorkerLost``: a worker died.
        ``WorkersError``: Ray asked for and not importable, or its cluster not reachable.
    """
    units = list(units)
    if plan.ray is not None:
        return run_ray_units(fn, units, plan, on_result, progress)
    if plan.workers == 1 or len(units) <= 1:
        return _run_here(fn, units, on_result, progress)
    return _Pool(fn, units, min(plan.workers, len(units)), on_result, progress).run()


def _run_here(fn, units, on_result, progress) -> list:
    ordered = Ordered(len(units), on_result, progress)
    for index, unit in enumerate(units):
        ordered.add(index, fn(unit))
    return ordered.results


# ----------------------------------------------------------------------------------------------- the pool
# Our own processes rather than multiprocessing.Pool (daemonic: a worker could not fork Lava's model processes)
# or concurrent.futures.ProcessPoolExecutor (not daemonic on 3.10, but a running task cannot be stopped, and
# its workers would carry no death signal): a unit must be stoppable mid-run, and its worker with it.
#
# Start method 'fork', deliberately: Lava forks its model processes inside each worker and needs 'fork'
# itself; a forked worker starts at once with torch, MuJoCo and Lava already imported (spawn or forkserver
# re-import them, seconds per worker) and with ``fn`` and the units already in memory, so only unit indices
# and results cross the pipe. get_context keeps multiprocessing's global start method unset (Lava sets it).
_FORK = mp.get_context("fork")


@dataclass
class _Worker:
    process: Any
    conn: Any
    index: int | None = None
    """The unit it runs (None: idle)."""


class _Pool:
    def __init__(self, fn, units, workers: int, on_result, progress):
        self.fn, self.units, self.count = fn, units, workers
        self.ordered = Ordered(len(units), on_result, progress)
        self.workers: list[_Worker] = []

    def run(self) -> list:
        try:
            self._start()
            self._loop()
        finally:
            # A signal during the stop waits for it (the workers must be gone before the command ends).
            with deferred(raise_after=sys.exc_info()[0] is None):
                self._stop()
        return self.ordered.results

    def _start(self) -> None:
        # Forked from this thread, with the death signal armed (run_units returns only after stopping them);
        # a stop signal during the forks is held back until every worker is known.
        method = mp.get_start_method(allow_none=True)
        with deferred(), children_die_with_parent():
            for _ in range(self.count):
                here, there = _FORK.Pipe()
                process = _FORK.Process(
                    target=_worker_main, args=(there, self.fn, self.units, method), name="neuroflyer-worker"
                )
                process.start()
                there.close()
                self.workers.append(_Worker(process, here))

    def _loop(self) -> None:
        total = len(self.units)
        todo = iter(range(total))
        failed: tuple[int, BaseException] | None = None
        while True:
            for worker in self.workers:
                if worker.index is None and failed is None:
                    worker.index = next(todo, None)
                    if worker.index is not None:
                        worker.conn.send(worker.index)
            busy = [w for w in self.workers if w.index is not None]
            if failed is not None:
                # Units before the failure still run to the end; those after it are stopped.
                for w in [w for w in busy if w.index > failed[0]]:
                    self._kill(w)
                busy = [w for w in self.workers if w.index is not None]
            if not busy:
                break
            ready = mp.connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for worker in busy:
                if worker.conn not in ready and worker.process.sentinel not in ready:
                    continue
                index, outcome = worker.index, self._receive(worker)
                worker.index = None
                if isinstance(outcome, _Failure):
                    exc = name_unit(outcome.exc, self.units[index], index, total)
                    if failed is None or index < failed[0]:
                        failed = (index, exc)
                else:
                    self.ordered.add(index, outcome)
        if failed is not None:
            raise failed[1]

    def _receive(self, worker: _Worker):
        try:
            if worker.conn.poll():
                kind, payload = worker.conn.recv()
                return _Failure(payload) if kind == "error" else payload
        except (EOFError, OSError):
            pass
        worker.process.join(1.0)
        code = worker.process.exitcode
        how = f"killed by {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit {code}"
        self.workers.remove(worker)
        return _Failure(WorkerLost(f"its worker process ended ({how})"))

    def _kill(self, worker: _Worker) -> None:
        self.workers.remove(worker)
        _end([worker])

    def _stop(self) -> None:
        idle = [w for w in self.workers if w.index is None]
        for w in idle:
            try:
                w.conn.send(None)  # no more units: the worker returns
            except OSError:
                pass
        _end(self.workers)
        self.workers = []


def _end(workers: list[_Worker]) -> None:
    """Busy workers get SIGTERM; every worker has ``STOP_TIMEOUT_S`` to exit, then it is killed and reaped."""
    for w in workers:
        if w.index is not None and w.process.is_alive():
            try:
                w.process.terminate()
            except OSError:
                pass
    processes = [w.process for w in workers]
    _join(processes, STOP_TIMEOUT_S)
    for p in processes:
        if p.is_alive():
            p.kill()
    _join(processes, STOP_TIMEOUT_S)
    for w in workers:
        w.conn.close()


def _join(processes, timeout: float) -> None:
    import time

    deadline = time.monotonic() + timeout
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))


@dataclass
class _Failure:
    exc: BaseException


# ------------------------------------------------------------------------------------------ in the worker
def _worker_main(conn, fn, units, start_method: str | None) -> None:
    """Run the units whose indices arrive on ``conn`` until ``None`` comes, or SIGTERM (``Terminated``)."""
    # multiprocessing forces a forked child's global start method to 'fork'; the caller's (often unset) is
    # put back, or Lava's import, which sets it, fails with "context has already been set".
    mp.set_start_method(start_method, force=True)
    # SIGINT and SIGHUP stay ignored (children_die_with_parent): the caller gets them and stops us.
    signal.signal(signal.SIGTERM, _terminated)
    one_thread_each()
    code = 0
    try:
        while (index := conn.recv()) is not None:
            try:
                result = fn(units[index])
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:
                conn.send(("error", _portable(exc)))
            else:
                conn.send(("ok", result))
    except (KeyboardInterrupt, EOFError, OSError):
        code = 1  # stopped, or the caller is gone: nothing to send
    finally:
        conn.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # the caller's atexit handlers and finalizers are not ours to run


def _terminated(signum, frame):
    raise Terminated(signum)


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, with the worker's traceback in its message's notes; else a
    ``UnitError`` naming its type and message."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        back = pickle.loads(pickle.dumps(exc))
        if type(back) is not type(exc):
            raise TypeError
    except Exception:
        back = UnitError(f"{type(exc).__name__}: {exc}")
    back.worker_traceback = text
    return back
