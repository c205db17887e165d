"""``run_units`` on Ray: every unit one Ray task of one CPU, the results delivered in the units' order.

``WorkerPlan.ray`` ``""`` or ``"local"`` starts a local cluster of ``WorkerPlan.workers`` CPUs for the run
(no dashboard, Ray's own log lines kept out of the terminal) and shuts it down after, also after Ctrl-C or an
error. An address joins that cluster, whose CPUs then bound how many units run at once; the cluster is left
running, and every node must have the same neuroflyer installed (tasks carry the function by reference).

Ray stays optional: without it, a plan that asks for it is refused in one line naming the install step.
"""

from __future__ import annotations

import logging
import signal
import threading
from contextlib import contextmanager

from neuroflyer.workers import Ordered, WorkerPlan, WorkersError, name_unit, one_thread_each

RAY_VERSION = "2.40.0"
"""The Ray release the project is tested with (pinned in pyproject's dev group)."""

LOCAL = ("", "local")
"""``WorkerPlan.ray`` values that start a local cluster."""


def require_ray():
    """The ``ray`` module; ``WorkersError`` in one line naming the install step where it is not importable."""
    try:
        import ray
    except ImportError as exc:
        raise WorkersError(
            f"Ray is not installed here ({exc}); install it with: pip install 'ray=={RAY_VERSION}' "
            "(a checkout's ./nf installs it with the dev group)"
        ) from None
    return ray


def _call(fn, unit):
    one_thread_each()
    return fn(unit)


def run_ray_units(fn, units: list, plan: WorkerPlan, on_result=None, progress=None) -> list:
    """``run_units`` for a plan with ``ray`` set (see ``neuroflyer.workers.run_units``)."""
    ray = require_ray()
    started = not ray.is_initialized()  # else a caller (a notebook, a study) joined a cluster: leave it up
    if started:
        options = {"log_to_driver": False, "logging_level": logging.ERROR}
        if plan.ray in LOCAL:
            options.update(num_cpus=plan.workers, include_dashboard=False)
        else:
            options.update(address=plan.ray)
        with _own_signal_handlers():
            ray.init(**options)
    try:
        return _run(ray, fn, units, on_result, progress)
    finally:
        if started:
            with _own_signal_handlers():
                ray.shutdown()


@contextmanager
def _own_signal_handlers():
    """Put back the stop signals' handlers after the block: ``ray.init`` installs a SIGTERM handler of its own
    (and never removes it), which would replace the command line's (``signals.terminate_as_interrupt``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            if handler is not None:
                signal.signal(sig, handler)


def _run(ray, fn, units: list, on_result, progress) -> list:
    task = ray.remote(num_cpus=1, max_retries=0)(_call)
    ordered = Ordered(len(units), on_result, progress)
    refs = {task.remote(fn, unit): i for i, unit in enumerate(units)}
    failed: tuple[int, BaseException] | None = None
    try:
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                index = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as err:
                    cause = err.cause if isinstance(err.cause, BaseException) else err
                    exc = name_unit(cause, units[index], index, len(units))
                    if failed is None or index < failed[0]:
                        failed = (index, exc)
                    continue
                except ray.exceptions.TaskCancelledError:
                    continue
                ordered.add(index, result)
            if failed is not None:
                # Units before the failure run to the end; those after it are cancelled.
                for ref, index in list(refs.items()):
                    if index > failed[0]:
                        ray.cancel(ref, force=True)
                        del refs[ref]
    finally:
        for ref in refs:  # a stop or an error here: nothing left running on the cluster
            ray.cancel(ref, force=True)
    if failed is not None:
        raise failed[1]
    return ordered.results
