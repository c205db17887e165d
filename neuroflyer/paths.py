"""Output paths checked before any long work starts, so a bad one costs a second, not a finished run.

``check_output`` is the one check of a file or folder a command writes; it refuses an output that is one of
the command's inputs, one that would replace a file of another kind (read from its first bytes, not its
suffix), and one inside the installed package's data (``models/policies/``) unless the command was given
``--allow-package-data`` (``add_package_data_flag``).
"""

from __future__ import annotations

import errno
import hashlib
import importlib.util
import os
import stat
import tempfile
import zipfile
from collections.abc import Iterable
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
    why = in_the_way(path)
    if why is not None:  # a link (even a dangling one), a FIFO, ...: nothing is written through it
        raise OutputPathError(f"{what} {path} {why}; remove it or give another path")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{what} {path} is not writable")
    _check_parent(path, what)
    return path


def check_destination(path: str | Path, what: str, kind: str | None = None) -> Path:
    """The guard of a file a Python API call writes (``nf.convert(out=...)``): ``check_output``'s checks with
    the package's data always refused, and the folder must exist (an API call creates none). Write it through
    ``atomic.atomic_path``. Raises ``OutputPathError``."""
    path = Path(path)
    data = package_data_dir()
    real = _real(path)
    if data is not None and (real == data or real.is_relative_to(data)):
        raise OutputPathError(
            f"{what} {path} lies in the installed package's data ({data}), which holds the shipped files; give "
            "another path"
        )
    if not os.path.isdir(path.parent):
        raise OutputPathError(f"{what} {path}: its folder {path.parent} does not exist (or is not a folder)")
    return check_output(path, what, kind, allow_package_data=True)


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


def file_sha256(path: str | Path) -> str:
    """The file's sha256, hex; read in blocks, so a large file is never held whole."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_input_file(path: str | Path, what: str) -> Path:
    """Raise ``InputPathError`` unless ``path`` is an existing regular file (a link to one counts).

    A directory, a FIFO, a socket or a device is named as what it is (opening a FIFO would wait for a writer).
    """
    path = Path(path)
    kind = not_a_file(path)
    if kind is not None:
        raise InputPathError(f"{what} {path} {kind}")
    return path


def not_a_file(path: str | Path) -> str | None:
    """None when ``path`` is (or links to) a regular file, else what it is instead, as a phrase ("is a
    directory, not a file", "does not exist", ...)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "is a symbolic link to nothing" if os.path.islink(path) else "does not exist"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if stat.S_ISREG(st.st_mode):
        return None
    if stat.S_ISDIR(st.st_mode):
        return "is a directory, not a file"
    return f"is {special_kind(st.st_mode)}, not a regular file"


def special_kind(mode: int) -> str:
    """What a file that is neither regular nor a directory is, with its article ("a FIFO (named pipe)")."""
    for test, name in (
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISLNK, "a symbolic link"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def in_the_way(path: str | Path, folder: bool = False) -> str | None:
    """Why an existing name a run writes in its folder cannot be used, as a phrase, or None (missing, or a
    regular file, or a real directory when ``folder``): links, even dangling ones, are not followed."""
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):  # a missing name, or a file in the way of its folder
        return None  # (the folder checks say which)
    except OSError as exc:
        return f"cannot be examined ({exc.strerror or exc})"
    if stat.S_ISDIR(mode):
        return None if folder else "is a directory, not a file"
    if stat.S_ISREG(mode) and not folder:
        return None
    found = "a file" if stat.S_ISREG(mode) else special_kind(mode)
    return f"is {found}, not a {'folder' if folder else 'regular file'}"


def read_regular(path: str | Path) -> bytes:
    """The bytes of ``path``, opened without following a link or waiting (``O_NOFOLLOW | O_NONBLOCK``);
    ``OSError`` (``ELOOP``, ``EINVAL``) unless it is a regular file."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file", str(path))
        chunks = []
        while chunk := os.read(fd, 1 << 20):
            chunks.append(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


class InputPathError(NeuroflyerError, ValueError):
    """An input path that is missing or is not a file."""


PACKAGE_DATA_FLAG = "--allow-package-data"

HDF5 = "netx (HDF5) file"
TORCH = "torch checkpoint"
NPZ = "NumPy archive"
PNG = "PNG image"
JSON = "JSON file"
TEXT = "text file"
BINARY = "binary file"
ACCEPTS = {JSON: {JSON}, TEXT: {TEXT, JSON}}
"""The kinds of existing file each kind of output may replace (any other kind: only itself)."""


def add_package_data_flag(parser) -> None:
    """``--allow-package-data`` on a command's argparse parser."""
    parser.add_argument(
        PACKAGE_DATA_FLAG,
        action="store_true",
        help="let this command write into the installed package's data (models/policies/), to regenerate the "
        "shipped files",
    )


def package_data_dir() -> Path | None:
    """The installed package's data folder (``neuroflyer/models/policies``), located without importing it."""
    try:
        spec = importlib.util.find_spec("neuroflyer.models")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(os.path.realpath(next(iter(spec.submodule_search_locations)))) / "policies"


def file_kind(path: str | Path) -> str | None:
    """What an existing file holds, read from its first bytes (None: missing, empty or not a file)."""
    path = Path(path)
    try:
        if not path.is_file():
            return None
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return None
    if not head:
        return None
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return HDF5
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return PNG
    if head.startswith(b"PK\x03\x04"):
        try:
            with zipfile.ZipFile(path) as z:
                names = z.namelist()
        except (OSError, zipfile.BadZipFile):
            return BINARY
        if any(n.endswith("data.pkl") for n in names):
            return TORCH
        return NPZ if names and all(n.endswith(".npy") for n in names) else BINARY
    if head[:1] == b"\x80":  # a pickle (torch's legacy format)
        return TORCH
    if b"\x00" in head:
        return BINARY
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        # the 4 KB may end inside a character
        try:
            text = head[:-3].decode("utf-8")
        except UnicodeDecodeError:
            return BINARY
    return JSON if text.lstrip()[:1] in ("{", "[") else TEXT


def _real(path: str | Path) -> Path:
    return Path(os.path.realpath(path))


def check_output(
    path: str | Path,
    what: str,
    kind: str | None = None,
    inputs: Iterable[tuple[str, str | Path | None]] = (),
    allow_package_data: bool = False,
    folder: bool = False,
) -> Path:
    """The one check of an output: raise ``OutputPathError`` before anything runs if ``path`` cannot be used.

    Refused: an output inside the installed package's data unless ``allow_package_data``; one that is the
    same file as one of ``inputs`` (``(what, path)`` pairs; None paths are skipped); an existing file whose
    content is of another kind than ``kind`` (a checkpoint where a netx file would go, say; an empty file may
    be replaced); a path that cannot be written (``check_output_file`` / ``check_output_dir``).
    """
    path = Path(path)
    data = package_data_dir()
    real = _real(path)
    if data is not None and not allow_package_data and (real == data or real.is_relative_to(data)):
        raise OutputPathError(
            f"{what} {path} lies in the installed package's data ({data}); pass {PACKAGE_DATA_FLAG} to write there"
        )
    for name, source in inputs:
        if source is None:
            continue
        src = _real(source)
        if src == real:
            raise OutputPathError(f"{what} {path} is also this command's input ({name}); give another path")
    if folder:
        return check_output_dir(path, what)
    check_output_file(path, what)
    if kind is not None:
        found = file_kind(path)
        if found is not None and found not in ACCEPTS.get(kind, {kind}):
            raise OutputPathError(
                f"{what} {path} holds a {found}; writing a {kind} there would destroy it (give another path or "
                "remove it first)"
            )
    return path
