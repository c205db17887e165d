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


@contextmanager
def stack_dumps_for_forks():
    """Processes forked inside the block dump their stacks on ``DUMP_SIGNAL`` into the yielded file's path."""
    fd, path = tempfile.mkstemp(prefix="neuroflyer-stacks-", suffix=".txt")
    handle = os.fdopen(fd, "w")
    try:
        faulthandler.register(DUMP_SIGNAL, file=handle, all_threads=True, chain=False)
        try:
            yield path
        finally:
            faulthandler.unregister(DUMP_SIGNAL)
    finally:
        handle.close()  # the children hold their own copy of the descriptor


def read_stacks(pids: list[int], path: str | None, settle_s: float = 0.2) -> dict[int, str]:
    """``{pid: stack text}`` of each live process in ``pids`` (those that do not answer are left out)."""
    out: dict[int, str] = {}
    if path is None or not Path(path).is_file():
        return out
    for pid in pids:
        start = os.path.getsize(path)
        try:
            os.kill(pid, DUMP_SIGNAL)
        except OSError:
            continue
        deadline, size = time.monotonic() + 2.0, start
        while time.monotonic() < deadline:
            time.sleep(settle_s / 4)
            now = os.path.getsize(path)
            if now > start and now == size:
                break
            size = now
        with open(path, errors="replace") as f:
            f.seek(start)
            text = f.read()
        if text:
            out[pid] = text
    return out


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
