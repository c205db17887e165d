"""Running a Lava graph so that it always ends cleanly.

lava 0.10.0 stops cleanly only after a run that succeeded: a model process that raises leaves the others
blocked, ``wait()`` never returns and ``stop()`` hangs. ``run_graph`` watches the model processes while it waits,
turns a child's exception into a ``LavaRunError`` naming the original cause, and makes sure none of the
processes its runtime forked outlives it, whatever happened: a failure, Ctrl-C, SIGTERM or SIGHUP (through
``neuroflyer.signals.terminate_as_interrupt``), or even SIGKILL of this process (the children are forked with
a death signal). Lava's private runtime attributes are reached only through ``neuroflyer.compat.lava``.

A run that stops making progress (a host -> chip -> host cycle in which one side never sends) is ended by a
watchdog: when no Lava step completes within ``stall_s`` seconds, it raises ``LavaStalled`` naming the
processes still inside that step (``neuroflyer.lava_stall`` reads their stacks) and cleans up as after any
failure. Progress is the caller's step counter where it has one (the closed loop's environment process writes
the Lava step it completed), else the model processes' CPU time: every wait in lava 0.10.0's Python runtime
blocks on a semaphore, so a stalled graph uses none.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from neuroflyer.compat import lava
from neuroflyer.errors import NeuroflyerError
from neuroflyer.lava_stall import StackDumps, inside_step
from neuroflyer.signals import Terminated, children_die_with_parent, deferred

T = TypeVar("T")


STOP_TIMEOUT_S = 10.0
"""How long a healthy runtime gets to stop before its model processes are terminated."""

END_TIMEOUT_S = 2.0
"""How long terminated model processes get to exit before they are killed."""

STALL_TIMEOUT_S = 60.0
"""Default watchdog bound: seconds without a completed Lava step before a run is ended (``--stall-timeout``).
A Lava step of the closed loop takes milliseconds on the CPU; the bound leaves room for a loaded machine and
a board's first steps."""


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


class LavaStalled(LavaRunError):
    """No Lava step completed within the watchdog's bound; the message names the processes still in the step."""


class LavaInterrupted(_Measured, KeyboardInterrupt):
    """Ctrl-C during a Lava run; still a KeyboardInterrupt, so command lines exit as for any interrupt."""


class LavaTerminated(LavaInterrupted, Terminated):
    """SIGTERM or SIGHUP during a Lava run (under ``terminate_as_interrupt``); carries ``signum`` like
    ``Terminated``, so a command line exits with 128 + signum."""


def run_graph(
    root,
    run_cfg,
    num_steps: int,
    read: Callable[[], T],
    progress: Callable[[], int] | None = None,
    stall_s: float | None = STALL_TIMEOUT_S,
) -> tuple[T, dict]:
    """Compile, start and run the graph ``root`` belongs to for ``num_steps``, ``read`` it, and always clean up.

    One ``run(RunSteps(num_steps))``. Whatever happens, the runtime is stopped and every process it forked is
    gone when this returns or raises (``shutdown``). A stop signal that arrives while the model processes are
    being forked is raised as soon as they all exist, so it still ends the run. Call it from the thread that
    stays until it returns (the children's death signal follows the thread that forked them).

    Args:
        root: any process of the graph.
        run_cfg: the Lava run configuration.
        num_steps: Lava time steps to run.
        read: called after the run, while the runtime is still up (``Var.get`` works only then).
        progress: the number of Lava steps completed so far, readable while the run goes on (None: the model
            processes' CPU time stands for it).
        stall_s: the watchdog's bound in seconds (None: no watchdog).

    Returns:
        ``(read(), timing)``: timing has ``compile_s``, ``startup_s`` (forking the model processes),
        ``run_s``, ``lava_steps`` and ``ms_per_lava_step``.

    Raises:
        UnsupportedVersion: lava-nc is not the version ``neuroflyer.compat.lava`` was written for.
        LavaRunError: a model process failed (its exception's type and message are in the error's message and
            attributes, its traceback in ``child_traceback``), or compiling or starting failed.
        LavaStalled: no Lava step completed within ``stall_s`` (a ``LavaRunError``).
        LavaInterrupted: Ctrl-C; ``LavaTerminated`` (also a ``Terminated``) for SIGTERM or SIGHUP.
    """
    from lava.magma.core.run_conditions import RunSteps

    lava.require()
    healthy = True
    stacks = StackDumps()
    try:
        t0 = time.perf_counter()
        executable = root.compile(run_cfg)
        t1 = time.perf_counter()
        # Held back while forking: interrupted there, lava could lose track of a child it has just forked.
        with deferred(), children_die_with_parent(), stacks.inherited():
            root.create_runtime(executable=executable)
        t2 = time.perf_counter()
        root.run(condition=RunSteps(num_steps=num_steps, blocking=False))
        _wait(root.runtime, watch=_Watch(root.runtime, progress, stall_s, stacks))
        t3 = time.perf_counter()
        result = read()
    except BaseException as exc:
        healthy = False
        raise _run_error(exc, root.runtime) from exc
    finally:
        # A signal during clean-up waits for it; after a failure the run is ending anyway.
        with deferred(raise_after=healthy):
            shutdown(root, healthy)
            stacks.close()
    timing = {
        "compile_s": t1 - t0,
        "startup_s": t2 - t1,
        "run_s": t3 - t2,
        "lava_steps": num_steps,
        "ms_per_lava_step": 1e3 * (t3 - t2) / num_steps,
    }
    return result, timing


def shutdown(root, healthy: bool) -> None:
    """Stop the runtime and make sure none of the processes it forked outlives this call.

    A run that finished is stopped through Lava's ``stop()``. After a failure or an interrupt that cannot
    work in lava 0.10.0 (the runtime services have exited or are blocked, and an interrupted ``wait`` may
    still hold their channel), so the runtime's own model processes are terminated (killed if they linger),
    its shared memory is released, and it is marked stopped (its ``__del__`` would otherwise try ``stop()``
    again and block). Processes this runtime did not fork are left alone. Nothing here raises: a clean-up
    step that fails must not replace the error that ended the run.

    Args:
        root: any process of the graph.
        healthy: the run finished; try Lava's own ``stop()`` first.
    """
    runtime = root.runtime
    if runtime is None:
        return
    if healthy and _call_with_timeout(runtime.stop, STOP_TIMEOUT_S):
        return
    _end(lava.model_processes(runtime), END_TIMEOUT_S)
    _call_with_timeout(lambda: lava.release_shared_memory(runtime), STOP_TIMEOUT_S)
    _call_with_timeout(lambda: lava.stop_watchdog(runtime), STOP_TIMEOUT_S)
    lava.mark_stopped(runtime)


def _end(processes: list, timeout: float) -> None:
    """Terminate the live ``processes``, wait up to ``timeout`` for them, kill what is left and reap it."""
    alive = [p for p in processes if _alive(p)]
    for signal_them in ("terminate", "kill"):
        for process in alive:
            try:
                getattr(process, signal_them)()
            except (OSError, ValueError):  # it ended meanwhile
                pass
        _wait_for(alive, timeout)
        alive = [p for p in alive if _alive(p)]
        if not alive:
            return


def _wait_for(processes: list, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    pending = [p for p in processes if _alive(p)]
    while pending and time.monotonic() < deadline:
        try:
            mp.connection.wait([p.sentinel for p in pending], max(0.0, deadline - time.monotonic()))
        except (OSError, ValueError):
            time.sleep(0.01)
        pending = [p for p in pending if _alive(p)]


class _ModelProcessEnded(RuntimeError):
    """A model process ended during the run while the others still waited for it."""


class _Stalled(RuntimeError):
    """No Lava step completed within the watchdog's bound (the message names where the run is stuck)."""


class _Watch:
    """The no-progress watchdog of one run: ``check()`` raises ``_Stalled`` once progress stops for ``stall_s``."""

    def __init__(self, runtime, progress, stall_s, stacks: StackDumps) -> None:
        self.runtime, self.stall_s, self.stacks = runtime, stall_s, stacks
        self.read = progress if progress is not None else self._cpu_ticks
        self.steps = progress is not None
        self.last, self.since = None, time.monotonic()

    def _cpu_ticks(self) -> int:
        total = 0
        for actor in lava.model_processes(self.runtime):
            try:
                fields = open(f"/proc/{actor.pid}/stat").read().rsplit(")", 1)[1].split()
                total += int(fields[11]) + int(fields[12])  # utime, stime (stat fields 14 and 15)
            except (OSError, ValueError, IndexError):
                pass
        return total

    def check(self) -> None:
        if self.stall_s is None:
            return
        now, value = time.monotonic(), self.read()
        if value != self.last:
            self.last, self.since = value, now
            return
        if now - self.since > self.stall_s:
            raise _Stalled(self.message())

    def message(self) -> str:
        names = lava.actor_names(self.runtime)
        stacks = self.stacks.read(list(names))
        stuck = [f"{names[pid]} in {where}" for pid, s in stacks.items() if (where := inside_step(s))]
        done = f"after Lava step {self.last}" if self.steps else "(no model process used CPU time)"
        if not stuck:
            return (
                f"no Lava step completed in {self.stall_s:g} s {done}; no host process is inside a step, so the "
                f"processes Lava does not run in Python (on Loihi 2: the chip) have not answered"
            )
        return f"no Lava step completed in {self.stall_s:g} s {done}; stalled: {'; '.join(stuck)}"


def _wait(runtime, poll_s: float = 0.05, grace_s: float = 1.0, watch: _Watch | None = None) -> None:
    """``runtime.wait()`` that cannot hang on a failed model process, and that Ctrl-C interrupts at once.

    In lava 0.10.0 a model that raises before sending its step's output leaves its receivers blocked, and the
    runtime service then waits for their answers forever, so ``wait()`` never returns. The wait therefore runs
    in a helper thread while this one watches the model processes: one that has ended while the wait is still
    pending ``grace_s`` later is a failure (a finished run keeps every model process alive until ``stop``).
    ``watch`` (the no-progress watchdog) is checked on every poll.
    """
    outcome: dict = {}

    def target():
        try:
            runtime.wait()
        except BaseException as exc:  # handed to the calling thread
            outcome["error"] = exc

    waiter = threading.Thread(target=target, name="lava-wait", daemon=True)
    waiter.start()
    actors = lava.model_processes(runtime)
    ended_at = None
    while waiter.is_alive():
        waiter.join(poll_s)
        if ended_at is None and not all(_alive(a) for a in actors):
            ended_at = time.monotonic()
        if ended_at is not None and waiter.is_alive() and time.monotonic() - ended_at > grace_s:
            raise _ModelProcessEnded(
                "a model process ended during the run; the others were left waiting for it"
            )
        if watch is not None and waiter.is_alive():
            watch.check()
    if "error" in outcome:
        raise outcome["error"]


def _run_error(exc: BaseException, runtime) -> LavaRunError | LavaInterrupted:
    """Turn what this process saw into an error that names the original cause."""
    child = lava.child_exception(runtime)
    if isinstance(exc, Terminated):
        err = LavaTerminated(exc.signum)
        err._set_cause("Terminated", str(exc))
        return err
    if isinstance(exc, KeyboardInterrupt):
        err = LavaInterrupted("interrupted (Ctrl-C)")
        err._set_cause("KeyboardInterrupt", "interrupted")
        return err
    if isinstance(exc, _Stalled):
        err = LavaStalled(f"stalled: {exc}")
        err._set_cause("LavaStalled", str(exc))
        return err
    if child is not None:
        cause, tb = child
        cause_type, cause_message = type(cause).__name__, str(cause)
    else:
        cause_type, cause_message, tb = type(exc).__name__, str(exc), getattr(exc, "trace", "")
    err = LavaRunError(f"{cause_type}: {cause_message}")
    err._set_cause(cause_type, cause_message, tb)
    return err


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
