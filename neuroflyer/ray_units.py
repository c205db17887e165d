"""``run_units`` on Ray: every unit one Ray task of one CPU, the results delivered in the units' order.

``WorkerPlan.ray`` ``""`` or ``"local"`` starts a local cluster of ``WorkerPlan.workers`` CPUs for the run
(no dashboard, Ray's own log lines kept out of the terminal) and shuts it down after, also after Ctrl-C or an
error. An address joins that cluster, whose CPUs then bound how many units run at once; the cluster is left
running, and every node must have the same neuroflyer installed (tasks carry the function by reference).

Joining is bounded: the address's port must accept a TCP connection within ``CONNECT_TIMEOUT_S``
(``check_reachable``, which a command calls before it creates its output folder), and ``ray.init`` must
return within ``JOIN_TIMEOUT_S`` (Ray itself retries a silent address for many minutes); either failure is a
``WorkersError`` in one line. A task whose Ray worker dies (``kill -9``, out of memory, a lost node) is a
``WorkerLost`` naming its unit, raised as ``--workers`` raises it: after every earlier unit was delivered, so
what a command wrote for them stays and ``--resume`` finishes the rest.

Ray stays optional: without it, a plan that asks for it is refused in one line naming the install step.
"""

from __future__ import annotations

import logging
import signal
import socket
import threading
from contextlib import contextmanager

from neuroflyer.worker_plan import (
    LOCAL,
    Ordered,
    WorkerLost,
    WorkerPlan,
    WorkersError,
    name_unit,
    one_thread_each,
    ray_host_port,
)

RAY_VERSION = "2.40.0"
"""The Ray release the project is tested with (pinned in pyproject's dev group)."""
CONNECT_TIMEOUT_S = 5.0
"""Seconds a cluster's address gets to accept a TCP connection."""
JOIN_TIMEOUT_S = 30.0
"""Seconds ``ray.init`` gets to join a cluster whose address answered."""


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


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Raise ``WorkersError`` unless ``address`` (``[ray://]HOST:PORT``) accepts a TCP connection within
    ``timeout_s``; a local cluster and ``auto`` pass (nothing to reach yet)."""
    where = ray_host_port(address)
    if where is None:
        return
    try:
        with socket.create_connection(where, timeout=timeout_s):
            pass
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise WorkersError(
            f"no Ray cluster at {address} ({why} within {timeout_s:g} s); start one there with "
            "'ray start --head', or give another address"
        ) from None


def _call(fn, unit):
    one_thread_each()
    return fn(unit)


def run_ray_units(fn, units: list, plan: WorkerPlan, on_result=None, progress=None) -> list:
    """``run_units`` for a plan with ``ray`` set (see ``neuroflyer.workers.run_units``)."""
    ray = require_ray()
    started = not ray.is_initialized()  # else a caller (a notebook, a study) joined a cluster: leave it up
    if started:
        _init(ray, plan)
    try:
        return _run(ray, fn, units, on_result, progress)
    finally:
        if started:
            with _own_signal_handlers():
                ray.shutdown()


def _init(ray, plan: WorkerPlan) -> None:
    options = {"log_to_driver": False, "logging_level": logging.ERROR}
    if plan.ray in LOCAL:
        options.update(num_cpus=plan.workers, include_dashboard=False)
        with _own_signal_handlers():
            _guarded_init(ray, plan.ray, options)
        return
    check_reachable(plan.ray)
    options.update(address=plan.ray)
    # In a thread of its own, waited for with a bound: Ray retries an address that accepts connections but
    # does not answer as a cluster for many minutes. Its SIGTERM handler is installed only from the main
    # thread, so here the command's own stop handling stays in place.
    outcome: dict = {}

    def join() -> None:
        try:
            _guarded_init(ray, plan.ray, options)
        except BaseException as exc:  # handed to the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=join, name="neuroflyer-ray-init", daemon=True)
    thread.start()
    thread.join(JOIN_TIMEOUT_S)
    if thread.is_alive():
        raise WorkersError(
            f"the Ray cluster at {plan.ray} did not let this process join within {JOIN_TIMEOUT_S:g} s "
            "(is it a Ray cluster's GCS address, of the same Ray version?)"
        )
    if "error" in outcome:
        raise outcome["error"]


def _guarded_init(ray, address: str, options: dict) -> None:
    try:
        ray.init(**options)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = "start a local Ray cluster" if address in LOCAL else f"join the Ray cluster at {address}"
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise WorkersError(f"could not {where}: {first}") from None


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
                except ray.exceptions.TaskCancelledError:
                    continue
                except ray.exceptions.RayError as err:
                    # The task's worker or node went away (WorkerCrashedError, NodeDiedError, ...).
                    first = (str(err).strip().splitlines() or [""])[0]
                    lost = WorkerLost(f"its Ray worker ended ({type(err).__name__}: {first})")
                    exc = name_unit(lost, units[index], index, len(units))
                else:
                    ordered.add(index, result)
                    continue
                if failed is None or index < failed[0]:
                    failed = (index, exc)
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
