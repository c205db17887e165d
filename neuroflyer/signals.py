"""SIGTERM and SIGHUP handled like Ctrl-C, so every command's interrupt path (save what finished, stop Lava's
model processes) also runs when a job scheduler or a closed terminal stops it."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived; a KeyboardInterrupt, so the code that handles Ctrl-C handles this too."""

    def __init__(self, signum: int):
        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(f"stopped by {self.name}")


def _raise_terminated(signum, frame):
    raise Terminated(signum)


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
