"""Running a Lava graph so that it always ends cleanly.

lava 0.10.0 stops cleanly only after a run that succeeded: a model process that raises leaves the others
blocked, ``wait()`` never returns and ``stop()`` hangs. ``run_graph`` watches the model processes while it waits,
turns a child's exception into a ``LavaRunError`` naming the original cause, and makes sure no forked model
process outlives it, whatever happened (Ctrl-C included).
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager
from typing import Any, TypeVar

from neuroflyer.errors import NeuroflyerError

T = TypeVar("T")


STOP_TIMEOUT_S = 10.0
"""How long a healthy runtime gets to stop before its model processes are terminated."""


class _Measured:
    """What a failed or interrupted run still hands back (closed loops fill in the episodes flown)."""

    cause_type: str = ""
    """Class name of the original exception (raised in a model process, or KeyboardInterrupt here)."""
    cause_message: str = ""
    """Its message."""
    child_traceback: str = ""
    """The traceback text from the model process, where the failure happened in one."""
    partial: Any = None
    """What the caller could recover of the interrupted work (closed loops: the episode flown so far)."""
    episodes: list = []
    """The complete episodes of earlier seeds, then ``partial``."""

    def _set_cause(self, cause_type: str, cause_message: str, child_traceback: str = "") -> None:
        self.cause_type, self.cause_message, self.child_traceback = cause_type, cause_message, child_traceback
        self.episodes = []


class LavaRunError(_Measured, NeuroflyerError, RuntimeError):
    """A Lava run that failed in a model process (or in compiling or starting); names the original cause."""


class LavaInterrupted(_Measured, KeyboardInterrupt):
    """Ctrl-C during a Lava run; still a KeyboardInterrupt, so command lines exit as for any interrupt."""


def run_graph(root, run_cfg, num_steps: int, read: Callable[[], T]) -> tuple[T, dict]:
    """Compile, start and run the graph ``root`` belongs to for ``num_steps``, ``read`` it, and always clean up.

    One ``run(RunSteps(num_steps))``. Whatever happens, the runtime is stopped and every model process forked
    for it is gone when this returns or raises (``shutdown``).

    Args:
        root: any process of the graph.
        run_cfg: the Lava run configuration.
        num_steps: Lava time steps to run.
        read: called after the run, while the runtime is still up (``Var.get`` works only then).

    Returns:
        ``(read(), timing)``: timing has ``compile_s``, ``startup_s`` (forking the model processes),
        ``run_s``, ``lava_steps`` and ``ms_per_lava_step``.

    Raises:
        LavaRunError: a model process failed (its exception's type and message are in the error's message and
            attributes, its traceback in ``child_traceback``), or compiling failed.
        LavaInterrupted: Ctrl-C.
    """
    from lava.magma.core.run_conditions import RunSteps

    before = set(mp.active_children())
    healthy = True
    try:
        t0 = time.perf_counter()
        executable = root.compile(run_cfg)
        t1 = time.perf_counter()
        with _sigint_ignored_in_children():
            root.create_runtime(executable=executable)
        t2 = time.perf_counter()
        root.run(condition=RunSteps(num_steps=num_steps, blocking=False))
        _wait(root.runtime)
        t3 = time.perf_counter()
        result = read()
    except BaseException as exc:
        healthy = False
        raise _run_error(exc, root.runtime) from exc
    finally:
        shutdown(root, before, healthy)
    timing = {
        "compile_s": t1 - t0,
        "startup_s": t2 - t1,
        "run_s": t3 - t2,
        "lava_steps": num_steps,
        "ms_per_lava_step": 1e3 * (t3 - t2) / num_steps,
    }
    return result, timing


def shutdown(root, before: set, healthy: bool) -> None:
    """Stop the runtime, then make sure no model process forked for it outlives this call.

    A run that finished is stopped through Lava's ``stop()``. After a failure or a Ctrl-C that cannot work in
    lava 0.10.0 (the runtime services have exited or are blocked, and an interrupted ``wait`` may still hold
    their channel), so the remaining model processes are terminated and the message infrastructure (shared
    memory) is shut down directly. lava 0.10.0 has no public call for that; the private attributes
    used are those of ``lava.magma.runtime.runtime.Runtime``.
    """
    runtime = root.runtime
    if runtime is not None:
        stopped = healthy and _call_with_timeout(runtime.stop, STOP_TIMEOUT_S)
        if not stopped:
            infra = getattr(runtime, "_messaging_infrastructure", None)
            for actor in getattr(infra, "actors", []):
                if _alive(actor):
                    actor.terminate()
            _call_with_timeout(infra.stop, STOP_TIMEOUT_S)
            watchdog = getattr(runtime, "_watchdog_manager", None)
            if watchdog is not None:
                _call_with_timeout(watchdog.stop, STOP_TIMEOUT_S)
            # Process.__del__ calls stop() again; a runtime marked stopped only re-runs the idempotent shutdowns.
            runtime._is_started = runtime._is_running = False
    for child in set(mp.active_children()) - before:
        child.join(timeout=1.0)
        if child.is_alive():
            child.terminate()
            child.join(timeout=1.0)
        if child.is_alive():
            child.kill()
            child.join(timeout=1.0)


class _ModelProcessEnded(RuntimeError):
    """A model process ended during the run while the others still waited for it."""


def _wait(runtime, poll_s: float = 0.05, grace_s: float = 1.0) -> None:
    """``runtime.wait()`` that cannot hang on a failed model process, and that Ctrl-C interrupts at once.

    In lava 0.10.0 a model that raises before sending its step's output leaves its receivers blocked, and the
    runtime service then waits for their answers forever, so ``wait()`` never returns. The wait therefore runs
    in a helper thread while this one watches the model processes: one that has ended while the wait is still
    pending ``grace_s`` later is a failure (a finished run keeps every model process alive until ``stop``).
    """
    outcome: dict = {}

    def target():
        try:
            runtime.wait()
        except BaseException as exc:  # handed to the calling thread
            outcome["error"] = exc

    waiter = threading.Thread(target=target, name="lava-wait", daemon=True)
    waiter.start()
    actors = runtime._messaging_infrastructure.actors
    ended_at = None
    while waiter.is_alive():
        waiter.join(poll_s)
        if ended_at is None and not all(_alive(a) for a in actors):
            ended_at = time.monotonic()
        if ended_at is not None and waiter.is_alive() and time.monotonic() - ended_at > grace_s:
            raise _ModelProcessEnded(
                "a model process ended during the run; the others were left waiting for it"
            )
    if "error" in outcome:
        raise outcome["error"]


def _run_error(exc: BaseException, runtime) -> LavaRunError | LavaInterrupted:
    """Turn what this process saw into an error that names the original cause."""
    child = _child_exception(runtime) if runtime is not None else None
    if isinstance(exc, KeyboardInterrupt):
        err = LavaInterrupted("interrupted (Ctrl-C)")
        err._set_cause("KeyboardInterrupt", "interrupted")
        return err
    if child is not None:
        cause, tb = child
        cause_type, cause_message = type(cause).__name__, str(cause)
    else:
        cause_type, cause_message, tb = type(exc).__name__, str(exc), getattr(exc, "trace", "")
    err = LavaRunError(f"{cause_type}: {cause_message}")
    err._set_cause(cause_type, cause_message, tb)
    return err


def _child_exception(runtime) -> tuple[BaseException, str] | None:
    """The first exception a model process reported (lava only logs it and raises a generic RuntimeError)."""
    infra = getattr(runtime, "_messaging_infrastructure", None)
    for actor in getattr(infra, "actors", []):
        try:
            reported = actor.exception
        except (OSError, EOFError, ValueError):
            continue
        if reported:
            return reported
    return None


def _alive(process: mp.Process) -> bool:
    try:
        return process.is_alive()
    except ValueError:  # lava closes the Process objects it joined
        return False


def _call_with_timeout(fn: Callable[[], object], timeout: float) -> bool:
    """Run ``fn`` in a daemon thread; True if it returned without raising within ``timeout`` seconds."""
    outcome: list[bool] = []

    def target():
        try:
            fn()
            outcome.append(True)
        except Exception:
            outcome.append(False)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout)
    return bool(outcome and outcome[0])


@contextmanager
def _sigint_ignored_in_children():
    """Fork the model processes with SIGINT ignored, so Ctrl-C reaches only this process, which stops them.

    Otherwise a terminal's Ctrl-C kills every model process mid-step and the runtime can no longer be stopped.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
