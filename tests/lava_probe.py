"""Signal a real ``neuroflyer`` command during its Lava run and count what it leaves behind.

Each run carries a unique environment tag, so every process descended from it is found whatever its parent
has become (an orphan is reparented to init). Shared memory is judged two ways: the ``/dev/shm/psm_*``
segments the command's processes had mapped when the signal came must all be gone, and no segment created
since the command started may be left that no live process maps (other people's runs keep theirs mapped).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import psutil

TAG = "NEUROFLYER_PROBE_TAG"
"""Environment variable holding the run's tag (inherited by every fork and exec)."""
SHM = Path("/dev/shm")


@dataclass
class ProbeResult:
    """What one signalled run left behind."""

    signum: int
    """The signal sent."""
    returncode: int
    """The command's exit status (negative: killed by that signal)."""
    forked_at_signal: int
    """Forked children of the command (same command line) alive when the signal was sent."""
    shm_at_signal: set = field(default_factory=set)
    """Shared-memory segments the command's processes had mapped then."""
    left: list = field(default_factory=list)
    """Tagged processes still alive once the run had time to end ("pid cmdline")."""
    shm_left: list = field(default_factory=list)
    """Segments of the run still linked then."""
    output: str = ""
    """The command's stdout and stderr."""


def neuroflyer_command() -> list[str]:
    script = Path(sys.executable).parent / "neuroflyer"
    return [str(script)] if script.exists() else [sys.executable, "-m", "neuroflyer.apps.cli"]


def tagged(tag: str) -> list[psutil.Process]:
    found = []
    for proc in psutil.process_iter():
        try:
            if proc.environ().get(TAG) == tag and proc.status() != psutil.STATUS_ZOMBIE:
                found.append(proc)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            pass
    return found


def _segments(maps_text: str) -> set[str]:
    return {
        line.split("/dev/shm/", 1)[1].split()[0] for line in maps_text.splitlines() if "/dev/shm/psm_" in line
    }


def mapped_by(pids) -> set[str]:
    found: set[str] = set()
    for pid in pids:
        try:
            found |= _segments(Path(f"/proc/{pid}/maps").read_text())
        except OSError:
            pass
    return found


def linked() -> set[str]:
    """The shared-memory segments that exist now."""
    return {name for name in os.listdir(SHM) if name.startswith("psm_")} if SHM.is_dir() else set()


def unowned(created: set[str], ours=()) -> set[str]:
    """Of ``created``, those still linked and mapped by no live process other than ``ours`` (pids)."""
    still = created & linked()
    if not still:
        return set()
    others = (int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit() and int(p.name) not in ours)
    return still - mapped_by(others)


def probe(args, signum: int, tmp_path: Path, children: int, delay_s: float, settle_s: float = 20.0):
    """Run ``neuroflyer ARGS``; once ``children`` forked children exist and ``delay_s`` later, send ``signum``.

    Then wait (up to ``settle_s``) for every tagged process to end and the run's segments to go, and report
    what is left. Whatever the outcome, tagged processes still alive at the end are killed.
    """
    tag = uuid.uuid4().hex
    shm_before = linked()
    log_path = tmp_path / f"probe-{tag}.log"
    with open(log_path, "w") as log:
        # stdout to a file, not a pipe: an orphan holding the pipe would block reading it.
        proc = subprocess.Popen(
            [*neuroflyer_command(), *args], env={**os.environ, TAG: tag}, stdout=log, stderr=subprocess.STDOUT
        )
    try:
        parent = psutil.Process(proc.pid)
        forked = _wait_for_forks(proc, parent, children)
        if delay_s:
            time.sleep(delay_s)
            forked = _forked(parent)
        tree = [proc.pid, *(c.pid for c in _children(parent))]
        shm_at_signal = mapped_by(tree)
        if proc.poll() is None:
            os.kill(proc.pid, signum)
        returncode = proc.wait(timeout=120)
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline:
            left, shm_left = tagged(tag), (shm_at_signal & linked()) | unowned(linked() - shm_before)
            if not left and not shm_left:
                break
            time.sleep(0.2)
        return ProbeResult(
            signum=signum,
            returncode=returncode,
            forked_at_signal=len(forked),
            shm_at_signal=shm_at_signal,
            left=[f"{p.pid} {' '.join(_cmdline(p))}" for p in left],
            shm_left=sorted(shm_left),
            output=log_path.read_text(),
        )
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        _kill_leftovers(tag)


def _kill_leftovers(tag: str) -> None:
    """Kill what a failed run left, the resource tracker last: once the others are gone it unlinks the
    segments they leaked and exits by itself; killed first, it would leak them for good."""
    for last in (False, True):
        if last:
            psutil.wait_procs(tagged(tag), timeout=5)
        for leftover in tagged(tag):
            if last or "resource_tracker" not in " ".join(_cmdline(leftover)):
                try:
                    leftover.kill()
                except psutil.NoSuchProcess:
                    pass


def _wait_for_forks(proc, parent, children: int, timeout: float = 120.0) -> list:
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        forked = _forked(parent)
        if len(forked) >= children:
            return forked
        time.sleep(0.01)
    raise AssertionError(f"{children} forked processes never existed together; exit status {proc.poll()}")


def _children(parent) -> list:
    try:
        return parent.children(recursive=True)
    except psutil.Error:
        return []


def _cmdline(proc) -> list[str]:
    try:
        return proc.cmdline()
    except psutil.Error:
        return []


def _forked(parent) -> list:
    """Children running the parent's own command line (forks, as opposed to the exec'd resource tracker)."""
    own = _cmdline(parent)
    return [c for c in _children(parent) if own and _cmdline(c) == own]


def live_children() -> list[psutil.Process]:
    """Live descendants other than the stdlib's resource tracker (one per interpreter, started by the first
    shared-memory use and meant to live until the interpreter exits)."""
    out = []
    for child in psutil.Process().children(recursive=True):
        try:
            if child.status() != psutil.STATUS_ZOMBIE and "resource_tracker" not in " ".join(child.cmdline()):
                out.append(child)
        except psutil.NoSuchProcess:
            pass
    return out
