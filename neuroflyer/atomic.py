"""Files written whole or not at all, and a failed write as one line naming the file.

- ``atomic_path(path)`` yields a temporary name in ``path``'s folder, ``.<stem>.<pid>.tmp<suffix>`` (the
  suffix kept, so writers that pick a format from it still do). When the block ends without an error the
  temporary is flushed to disk and renamed over ``path`` (``os.replace``): a reader, or a command stopped at
  any moment, finds the old file or the new one, never a part. On an error the temporary is removed (and a
  ``NeuroflyerError`` from the block that names the temporary names ``path`` instead).
- ``write_bytes`` / ``write_text``: one file written that way; ``scratch_path``: a temporary that is always
  removed.
- ``append_record(path, data)``: one ``os.write`` of a whole record (ending in a newline) to an append-only
  file; a write that fails part-way is cut back off, so the file still ends after its last whole record.
- An ``OSError`` while writing (a full disk, a read-only file system) is raised as ``OutputWriteError``, a
  ``NeuroflyerError``: the command prints one line naming the file and exits with 2.
- Nothing is written through a link: a final name that is a symbolic link (even a dangling one), a FIFO, a
  socket or a device is refused with ``OutputWriteError`` before anything is written (replacing it would
  hide what was planted; appending through it would write outside the folder), a temporary name someone
  planted is removed first and created with ``O_EXCL``, and records are appended with ``O_NOFOLLOW |
  O_NONBLOCK`` to a descriptor checked to be a regular file.
- Temporaries of a process that no longer exists (one killed by SIGKILL) are removed the next time a file of
  the same name is written into that folder.
"""

from __future__ import annotations

import errno
import os
import re
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from neuroflyer.errors import NeuroflyerError


class OutputWriteError(NeuroflyerError):
    """Writing an output file failed (``errno`` as the ``OSError`` had it); what was complete is kept."""

    def __init__(self, path: str | Path, exc: OSError):
        self.path = Path(path)
        self.errno = exc.errno
        reason = exc.strerror or str(exc) or type(exc).__name__
        super().__init__(f"cannot write {self.path}: {reason}; what was complete is kept")


NOT_REGULAR = errno.EINVAL
"""The errno a refused final name (a link, a FIFO, ...) is reported with."""


def _refused(path: Path, kind: str) -> OutputWriteError:
    return OutputWriteError(
        path,
        OSError(NOT_REGULAR, f"it is {kind}, not a regular file (refused: nothing is written through it)"),
    )


def check_replaceable(path: str | Path) -> Path:
    """Raise ``OutputWriteError`` if ``path`` exists and is not a regular file itself (a symbolic link, even a
    dangling one, a FIFO, a socket, a device; a directory is left to the rename's own error)."""
    from neuroflyer.paths import special_kind

    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return path
    except OSError as exc:
        raise OutputWriteError(path, exc) from exc
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise _refused(path, special_kind(mode))
    return path


def open_regular(path: str | Path, flags: int, mode: int = 0o666) -> int:
    """``os.open(path, flags)`` that never follows a link in the last component nor waits (``O_NOFOLLOW |
    O_NONBLOCK``), and raises ``OutputWriteError`` unless the file opened is a regular file."""
    from neuroflyer.paths import special_kind

    path = Path(path)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, mode)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _refused(path, "a symbolic link") from None
        if exc.errno == errno.ENXIO:  # a FIFO opened to write, without a reader
            raise _refused(path, "a FIFO (named pipe)") from None
        raise OutputWriteError(path, exc) from exc
    st_mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(st_mode):
        os.close(fd)
        raise _refused(path, "a directory" if stat.S_ISDIR(st_mode) else special_kind(st_mode))
    return fd


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def temporary_name(path: Path, pid: int | None = None) -> Path:
    """``.<stem>.<pid>.tmp<suffix>`` beside ``path``."""
    return path.with_name(f".{path.stem}.{os.getpid() if pid is None else pid}.tmp{path.suffix}")


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove the temporaries of ``path`` left by processes that no longer exist; returns those removed."""
    pattern = re.compile(rf"\.{re.escape(path.stem)}\.(\d+)\.tmp{re.escape(path.suffix)}")
    removed = []
    try:
        siblings = list(path.parent.iterdir())
    except OSError:
        return removed
    for sibling in siblings:
        m = pattern.fullmatch(sibling.name)
        if m is not None and not pid_alive(int(m.group(1))):
            try:
                sibling.unlink()
                removed.append(sibling)
            except OSError:
                pass
    return removed


def _fresh_temporary(path: Path) -> Path:
    """This process's temporary name for ``path``, with whatever was planted there removed (a link is
    removed, not followed)."""
    tmp = temporary_name(path)
    try:
        tmp.unlink()
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise OutputWriteError(tmp, exc) from exc
    return tmp


def _fsync(path: Path) -> None:
    fd = open_regular(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; renamed to ``path`` once the block has finished without an error.

    Raises:
        OutputWriteError: an ``OSError`` in the block or in the rename (a full disk, say); ``path`` is left
            as it was and the temporary is removed.
    """
    path = check_replaceable(path)
    remove_stale_temporaries(path)
    tmp = _fresh_temporary(path)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputWriteError(path, exc) from exc
    except NeuroflyerError as exc:  # a writer's refusal names the file the caller asked for, not ours
        if len(exc.args) == 1 and isinstance(exc.args[0], str):
            exc.args = (exc.args[0].replace(str(tmp), str(path)),)
        raise
    finally:
        try:
            tmp.unlink()
        except OSError:  # renamed already, or never made
            pass


@contextmanager
def scratch_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary name beside ``path`` for a file needed only within the block; removed at its end."""
    path = Path(path)
    remove_stale_temporaries(path)
    tmp = _fresh_temporary(path)
    try:
        yield tmp
    except OSError as exc:
        raise OutputWriteError(tmp, exc) from exc
    finally:
        try:
            tmp.unlink()
        except OSError:
            pass


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        if n <= 0:  # a file system that takes nothing without saying why
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        view = view[n:]


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through ``atomic_path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fd = open_regular(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            _write_all(fd, data)
        finally:
            os.close(fd)
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through ``atomic_path``."""
    return write_bytes(path, text.encode("utf-8"))


def append_record(path: str | Path, data: bytes) -> None:
    """Append ``data`` (whole records, each ending in a newline) to ``path`` in one write, flushed to disk.

    A write that fails part-way is cut back to the file's previous end, so the file never ends inside a
    record because of it (a kill during the write may still leave a torn last line; readers skip it).

    Raises:
        OutputWriteError: the write failed (a full disk, say); the file holds what it held before.
    """
    path = Path(path)
    if not data.endswith(b"\n"):
        raise ValueError("an appended record ends in a newline")
    fd = open_regular(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        end = os.fstat(fd).st_size
        try:
            _write_all(fd, data)
            os.fsync(fd)
        except OSError as exc:
            try:
                os.ftruncate(fd, end)
            except OSError:
                pass
            raise OutputWriteError(path, exc) from exc
    finally:
        os.close(fd)
