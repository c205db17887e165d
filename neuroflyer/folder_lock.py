"""One writer per output folder: an exclusive ``flock`` on ``<folder>/.neuroflyer.lock`` for the whole run.

``lock_folder(folder, what)`` takes the lock without waiting, writes this process's pid into the lock file and
keeps it until ``release`` (or ``release_all``, which the command line calls when a command ends) or until the
process ends: the kernel drops a ``flock`` with the last open descriptor of its file, so a run killed by
SIGKILL never leaves its folder locked. A folder already locked by another process is refused with
``FolderBusyError`` (one line naming the folder and the holder's pid). Within one process the lock is
re-entrant: a command that checks a folder twice holds it once. Processes forked while it is held share
the descriptor (Lava's model processes die with their parent); programs started with ``exec`` do not inherit
it. The lock file stays in the folder (removing it would let a third writer lock a new file while a second
still waits on the old one).

The lock file is opened with ``O_NOFOLLOW | O_NONBLOCK`` and must be a regular file: a symbolic link planted
at its name (whose target the pid would overwrite, or create), a FIFO (whose opening would wait for a writer)
or anything else is refused with ``LockFileError``, one line, before a byte is written.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
from pathlib import Path

from neuroflyer.errors import NeuroflyerError

LOCK_NAME = ".neuroflyer.lock"
"""The lock file inside a locked folder."""


class FolderBusyError(NeuroflyerError):
    """Another process holds the folder's lock."""


class LockFileError(FolderBusyError):
    """The folder's lock file is not a regular file (a symbolic link, a FIFO, a folder, ...)."""


def _open_lock_file(path: Path, flags: int, what: str) -> int:
    """``path`` opened with ``flags`` (never through a link, never waiting); ``LockFileError`` unless it is a
    regular file. ``FileNotFoundError`` passes through."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o666)
    except FileNotFoundError:
        raise
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise LockFileError(_in_the_way(path, what, "a symbolic link")) from None
        if exc.errno in (errno.EISDIR, errno.ENXIO):  # ENXIO: a FIFO opened to write with no reader
            raise LockFileError(_in_the_way(path, what, _kind(path))) from None
        raise
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise LockFileError(_in_the_way(path, what, _kind(path)))
    return fd


def _kind(path: Path) -> str:
    from neuroflyer.paths import special_kind

    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return "not a regular file"
    return "a directory" if stat.S_ISDIR(mode) else special_kind(mode)


def _in_the_way(path: Path, what: str, kind: str) -> str:
    return (
        f"the lock file {path} of {what} {path.parent} is {kind}, not a regular file; refused (a run writes "
        "nothing through it): remove it"
    )


class FolderLock:
    """A held lock (see the module docstring); a context manager that releases it at the end of the block."""

    def __init__(self, folder: Path, fd: int):
        self.folder = folder
        self.fd = fd
        self.depth = 1

    def release(self) -> None:
        self.depth -= 1
        if self.depth > 0:
            return
        _held.pop(self.folder, None)
        try:
            os.close(self.fd)  # closing the last descriptor drops the flock
        except OSError:
            pass

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


_held: dict[Path, FolderLock] = {}
"""Folders this process holds (resolved path -> lock)."""


def holder_pid(folder: str | Path) -> int | None:
    """The pid written in ``folder``'s lock file (the last process that held it), if any."""
    try:
        fd = _open_lock_file(Path(folder) / LOCK_NAME, os.O_RDONLY, "the folder")
    except (OSError, LockFileError):
        return None
    try:
        text = os.read(fd, 64).decode(errors="replace").strip()
    except OSError:
        return None
    finally:
        os.close(fd)
    return int(text) if text.isdigit() else None


def _busy(key: Path, what: str) -> FolderBusyError:
    pid = holder_pid(key)
    holder = f"process {pid}" if pid is not None else "another process"
    return FolderBusyError(
        f"{what} {key} is in use by {holder} (another neuroflyer run writing there); wait for it to end or "
        "give another folder"
    )


def check_free(folder: str | Path, what: str = "output folder") -> None:
    """Raise ``FolderBusyError`` if another process holds ``folder``'s lock; creates and keeps nothing.

    A command calls it first, so a second writer is refused before its slow checks (loading torch, say).
    """
    key = Path(os.path.realpath(folder))
    if key in _held:
        return
    try:
        fd = _open_lock_file(key / LOCK_NAME, os.O_RDONLY, what)
    except OSError:
        return  # no lock file (or no folder): nobody holds it; ``lock_folder`` says what else is wrong
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise _busy(key, what) from None
    except OSError:
        pass
    finally:
        os.close(fd)


def lock_folder(folder: str | Path, what: str = "output folder") -> FolderLock:
    """Lock the existing directory ``folder`` for this process, or raise ``FolderBusyError`` at once."""
    key = Path(os.path.realpath(folder))
    held = _held.get(key)
    if held is not None:
        held.depth += 1
        return held
    path = key / LOCK_NAME
    try:
        fd = _open_lock_file(path, os.O_RDWR | os.O_CREAT, what)
    except OSError as exc:
        raise FolderBusyError(f"cannot lock {what} {key}: {exc.strerror or exc}") from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise _busy(key, what) from None
    except OSError as exc:
        os.close(fd)
        raise FolderBusyError(f"cannot lock {what} {key}: {exc.strerror or exc}") from exc
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError:
        pass  # the pid is a courtesy for the refused; the lock holds without it
    lock = FolderLock(key, fd)
    _held[key] = lock
    return lock


def release_all() -> None:
    """Release every lock this process holds (the end of a command)."""
    for lock in list(_held.values()):
        lock.depth = 1
        lock.release()
