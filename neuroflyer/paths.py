"""Output paths checked before any long work starts, so a bad one costs a second, not a finished run."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from neuroflyer.errors import NeuroflyerError


class OutputPathError(NeuroflyerError, ValueError):
    """An output path that cannot be written."""


def _existing_ancestor(path: Path) -> Path:
    for parent in path.parents:
        if parent.exists():
            return parent
    return Path(".")


def check_output_file(path: str | Path, what: str = "output file") -> Path:
    """Raise ``OutputPathError`` unless ``path`` can be written as a file (its folders may not exist yet)."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{what} {path} is a directory; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{what} {path} is not writable")
    _check_parent(path, what)
    return path


def check_output_dir(path: str | Path, what: str = "output directory") -> Path:
    """Raise ``OutputPathError`` unless ``path`` is, or can be made, a directory this process can write into.

    Creates nothing: writability is proven with a temporary file in the directory or, where it does not exist
    yet, in its nearest existing ancestor (permission bits alone would pass a read-only file system, and root
    passes every ``os.access`` check). Returns the path made absolute.
    """
    out = Path(os.path.abspath(path))
    for parent in (out, *out.parents):
        if parent.exists() and not parent.is_dir():
            where = "is" if parent == out else f"lies under {parent}, which is"
            raise OutputPathError(f"{what} {out} {where} a file, not a directory")
    existing = next(p for p in (out, *out.parents) if p.exists())
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise OutputPathError(f"cannot write to {what} {out}: {exc.strerror or exc}") from exc
    return out


def _check_parent(path: Path, what: str) -> None:
    ancestor = _existing_ancestor(path.absolute())
    if not ancestor.is_dir():
        raise OutputPathError(f"{what} {path}: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} {path}: cannot create it in {ancestor} (not writable)")


def check_input_file(path: str | Path, what: str) -> Path:
    """Raise ``InputPathError`` unless ``path`` is an existing file."""
    path = Path(path)
    if path.is_dir():
        raise InputPathError(f"{what} {path} is a directory, not a file")
    if not path.exists():
        raise InputPathError(f"{what} {path} does not exist")
    return path


class InputPathError(NeuroflyerError, ValueError):
    """An input path that is missing or is not a file."""
