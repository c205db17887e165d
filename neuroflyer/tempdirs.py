"""Temporary folders of a run: removed when it ends, and by a later run when their process no longer exists.

``run_tempdir(prefix)`` makes ``<tmp>/<prefix><pid>-<random>`` and removes it when the block ends, however it
ends. A run killed by SIGKILL cannot remove its own; the next ``run_tempdir`` with that prefix removes every
folder of that prefix whose pid is no longer a live process.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from neuroflyer.atomic import pid_alive


def remove_stale_tempdirs(prefix: str, root: str | Path | None = None) -> list[Path]:
    """Remove ``<root>/<prefix><pid>-*`` folders of processes that no longer exist; returns those removed."""
    root = Path(root or tempfile.gettempdir())
    pattern = re.compile(rf"{re.escape(prefix)}(\d+)-.+")
    removed = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m is None or pid_alive(int(m.group(1))):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
                removed.append(entry)
        except OSError:
            pass
    return removed


@contextmanager
def run_tempdir(prefix: str, root: str | Path | None = None) -> Iterator[Path]:
    """A fresh temporary folder for the block, named after this process; stale ones of dead runs go first."""
    remove_stale_tempdirs(prefix, root)
    path = Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=root))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)
