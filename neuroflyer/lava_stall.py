"""Where a stalled Lava run is stuck: the Python stack of every process its runtime forked, read without
stopping them.

Each forked process inherits a ``faulthandler`` registration for ``SIGUSR2`` made just before the fork (and
dropped in this process right after), so signalling one writes its threads' stacks into a file shared by all of
them; they are signalled one at a time and each one's part is read back. A process whose stack holds a
ProcessModel phase (``run_spk``, the management phases, ``run_async``) has not finished the Lava step it is in;
the others (finished ones, the runtime service) wait for the next command.
"""

from __future__ import annotations

import faulthandler
import os
import re
import signal
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

DUMP_SIGNAL = signal.SIGUSR2
PHASES = ("run_spk", "run_pre_mgmt", "run_lrn", "run_post_mgmt", "run_async")
"""ProcessModel methods that run a step's work; a stack holding one is inside a step."""
_FRAME = re.compile(r'File "(?P<file>[^"]+)", line (?P<line>\d+) in (?P<func>\S+)')


class StackDumps:
    """The file the forked processes dump their stacks into: created unlinked, so nothing is left behind; this
    process reads it through its own descriptor until ``close``."""

    def __init__(self) -> None:
        fd, path = tempfile.mkstemp(prefix="neuroflyer-stacks-", suffix=".txt")
        os.unlink(path)
        self.fd = fd

    @contextmanager
    def inherited(self):
        """Processes forked inside the block dump their stacks on ``DUMP_SIGNAL``; this one does not."""
        faulthandler.register(DUMP_SIGNAL, file=self.fd, all_threads=True, chain=False)
        try:
            yield self
        finally:
            faulthandler.unregister(DUMP_SIGNAL)

    def read(self, pids: list[int], settle_s: float = 0.05) -> dict[int, str]:
        """``{pid: stack text}`` of each live process in ``pids`` (those that do not answer are left out)."""
        out: dict[int, str] = {}
        for pid in pids:
            start = size = os.fstat(self.fd).st_size
            try:
                os.kill(pid, DUMP_SIGNAL)
            except OSError:
                continue
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                time.sleep(settle_s / 5)
                now = os.fstat(self.fd).st_size
                if now > start and now == size:
                    break
                size = now
            text = os.pread(self.fd, size - start, start).decode(errors="replace")
            if text:
                out[pid] = text
        return out

    def close(self) -> None:
        os.close(self.fd)


def inside_step(stack: str) -> str | None:
    """For a stack inside a step: "run_spk (models.py:43), in recv", its phase and the call the phase is in;
    else None."""
    for block in re.split(r"\n(?=(?:Current thread|Thread) 0x)", stack):
        frames = [m.groupdict() for m in _FRAME.finditer(block)]  # faulthandler lists the innermost first
        at = next((i for i, f in enumerate(frames) if f["func"] in PHASES), None)
        if at is not None:
            phase, called = frames[at], frames[max(at - 1, 0)]
            return f"{phase['func']} ({Path(phase['file']).name}:{phase['line']}), in {called['func']}"
    return None
