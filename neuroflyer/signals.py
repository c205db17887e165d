"""Stop signals: how a command is stopped, and how the processes it forks are never left behind.

- ``terminate_as_interrupt``: SIGTERM and SIGHUP handled like Ctrl-C, so every command's interrupt path (save
  what finished, stop Lava's model processes) also runs when a job scheduler or a closed terminal stops it;
  ``interrupts_recorded`` and ``received`` tell a stop whose exception a library turned into another.
- ``deferred``: a stop signal that arrives while processes are being forked or cleaned up is held back until
  that is done, then raised; dropping it (as ignoring SIGINT would) lets the run go on as if nothing happened.
- ``children_die_with_parent``: processes forked within it are killed by the kernel when their parent dies,
  even by SIGKILL, which no handler sees (Linux ``PR_SET_PDEATHSIG``); a terminal's Ctrl-C and hang-up reach
  only the parent, which stops them.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
"""Signals that ``terminate_as_interrupt`` turns into ``Terminated``."""

DEFERRED_SIGNALS = (signal.SIGINT, *STOP_SIGNALS)
"""Signals ``deferred`` holds back, where Python handles them (a default action that kills stays as it is)."""

PR_SET_PDEATHSIG = 1
"""prctl option (linux/prctl.h): the signal this process gets when the thread that forked it ends."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived; a KeyboardInterrupt, so the code that handles Ctrl-C handles this too."""

    def __init__(self, signum: int):
        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(f"stopped by {self.name}")


_received: list[int] = []
"""Stop signals that reached a handler of this module, in order."""


def received() -> int | None:
    """The first stop signal (SIGINT included, under ``interrupts_recorded``) a handler here has raised, or
    None. A signal that lands inside a C extension's import surfaces as that library's ImportError; this tells
    the command line that the error is the signal's."""
    return _received[0] if _received else None


def _raise_terminated(signum, frame):
    _received.append(signum)
    raise Terminated(signum)


def _raise_interrupt(signum, frame):
    _received.append(signum)
    raise KeyboardInterrupt


@contextmanager
def terminate_as_interrupt():
    """Within the block, SIGTERM and SIGHUP raise ``Terminated`` in the main thread (elsewhere: no change)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _raise_terminated) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextmanager
def interrupts_recorded():
    """Within the block, Ctrl-C raises ``KeyboardInterrupt`` as by default, and is recorded (``received``,
    emptied on entry)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    previous = signal.signal(signal.SIGINT, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def deferred(raise_after: bool = True):
    """Hold back SIGINT, SIGTERM and SIGHUP (those Python handles) until the block ends, then raise the first.

    The held signal's own handler runs once the block has ended (Ctrl-C: ``KeyboardInterrupt``; under
    ``terminate_as_interrupt``: ``Terminated``), unless the block raised or ``raise_after`` is False (the
    caller is already ending with an error or an interrupt). A second signal while one is held runs its
    handler at once, so a block that hangs can still be interrupted. Outside the main thread: no change.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in DEFERRED_SIGNALS}
    previous = {sig: handler for sig, handler in previous.items() if callable(handler)}
    held: list[int] = []

    def hold(signum, frame):
        if held:
            previous[signum](signum, frame)
        else:
            held.append(signum)

    for sig in previous:
        signal.signal(sig, hold)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if held and raise_after:
        previous[held[0]](held[0], None)


_forking: dict[int, int] = {}
"""Threads inside ``children_die_with_parent`` (thread ident -> this process's pid)."""
_prctl = None
"""libc's prctl, loaded in the parent (a forked child should not start loading libraries)."""
_hook_lock = threading.Lock()
_hook_installed = False


def _after_fork_in_child() -> None:
    # A forked child has one thread, the one that forked; its ident is the parent's thread's ident.
    parent = _forking.get(threading.get_ident())
    _forking.clear()
    if parent is None:
        return
    if _prctl is not None:
        _prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the death signal was armed
            os._exit(1)
    # The parent stops its children on Ctrl-C or hang-up; SIGTERM (Process.terminate) must end them.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _load_prctl() -> None:
    global _prctl
    if _prctl is None and sys.platform.startswith("linux"):
        import ctypes  # here: the command line imports this module before anything else, so it stays light

        libc = ctypes.CDLL(None, use_errno=True)
        _prctl = libc.prctl
        _prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]


def _install_hook() -> None:
    global _hook_installed
    with _hook_lock:
        if _hook_installed:
            return
        _load_prctl()
        # os.register_at_fork has no way to unregister, so the hook stays and acts only for threads in
        # the block. Only os.fork runs it (multiprocessing's fork start method); a spawned or exec'd process
        # such as the resource tracker, which must outlive us to unlink shared memory, is not touched.
        os.register_at_fork(after_in_child=_after_fork_in_child)
        _hook_installed = True


def exec_dies_with_parent(signum: int = signal.SIGTERM):
    """A ``preexec_fn`` for ``subprocess.Popen``: the program started gets ``signum`` when the thread that
    started it ends, its process killed by SIGKILL included (Linux; elsewhere it does nothing), and exits at once
    if that process died before the signal was armed. SIGTERM by default, so that a ``neuroflyer`` command
    saves what it finished. libc's prctl is loaded here, in the parent."""
    _load_prctl()
    prctl, parent = _prctl, os.getpid()

    def arm() -> None:
        if prctl is not None:
            prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
            if os.getppid() != parent:
                os._exit(1)

    return arm


@contextmanager
def children_die_with_parent():
    """Every process this thread forks within the block dies when this thread's process dies.

    In each child, right after the fork: death signal SIGKILL (Linux; elsewhere only the signal settings
    below), SIGINT and SIGHUP ignored (they reach a terminal's whole process group; the parent handles them
    and stops its children), SIGTERM back to its default action (``Process.terminate`` ends the child at once,
    not through a Python handler inherited from the parent). The kernel sends the death signal when the
    *thread* that forked ends, so fork and stop the children from the same thread, as ``run_graph`` does.
    """
    _install_hook()
    ident = threading.get_ident()
    _forking[ident] = os.getpid()
    try:
        yield
    finally:
        _forking.pop(ident, None)
