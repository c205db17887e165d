"""The run directory: what may be written into it, its config files, and checkpoints written whole or not at all."""

from __future__ import annotations

import json
import re
from pathlib import Path

from neuroflyer import atomic
from neuroflyer.errors import NeuroflyerError
from neuroflyer.folder_lock import FolderLock, lock_folder
from neuroflyer.paths import check_output, in_the_way

_CHECKPOINT = re.compile(r"model_(\d+)\.pt")
_CONFIG = re.compile(r"config(\.\d+)?\.json")


class RunDirError(NeuroflyerError, ValueError):
    """An output directory a training run cannot use."""


def checkpoint_path(out_dir: Path, iteration: int) -> Path:
    """rsl-rl's name for the checkpoint of a finished iteration."""
    return out_dir / f"model_{iteration}.pt"


def check(out_dir: Path, first_iteration: int, resuming: bool, allow_package_data: bool = False) -> None:
    """Check that ``out_dir`` is, or can be made, a writable directory without checkpoints this run would overwrite.

    A fresh run needs a directory without checkpoints; a resumed run may share its directory with the run it
    continues, as long as no checkpoint from ``first_iteration`` on is already there. A directory in the
    package's data (``models/policies/``) needs ``allow_package_data``.
    """
    check_output(out_dir, "run directory (--out)", allow_package_data=allow_package_data, folder=True)
    names = [p.name for p in out_dir.iterdir()] if out_dir.is_dir() else []
    for name in names:
        if _CHECKPOINT.fullmatch(name) or _CONFIG.fullmatch(name):
            why = in_the_way(out_dir / name)  # links are not followed, FIFOs not opened
            if why is not None:
                raise RunDirError(f"{out_dir / name} is in the way: it {why} (nothing is written through it)")
    taken = sorted(int(m.group(1)) for name in names if (m := _CHECKPOINT.fullmatch(name)) is not None)
    if taken and not resuming:
        raise RunDirError(
            f"{out_dir} already holds a training run (model_{taken[-1]}.pt); resume it with --resume or "
            f"give another --out"
        )
    later = [it for it in taken if it >= first_iteration]
    if later:
        raise RunDirError(
            f"{out_dir} already holds model_{later[0]}.pt, which this run (from iteration {first_iteration}) "
            f"would overwrite; give another --out"
        )


def lock(out_dir: Path) -> FolderLock:
    """Create ``out_dir`` and lock it for this run (``neuroflyer.folder_lock``); a context manager."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunDirError(f"cannot create the run directory {out_dir} ({exc.strerror or exc})") from exc
    return lock_folder(out_dir, "run directory (--out)")


def write_config(out_dir: Path, record: dict) -> Path:
    """``config.json`` for the first run in ``out_dir`` (created here); each later (resumed) run adds
    ``config.<n>.json``."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunDirError(f"cannot create the run directory {out_dir} ({exc.strerror or exc})") from exc
    path, n = out_dir / "config.json", 0
    while path.exists():
        n += 1
        path = out_dir / f"config.{n}.json"
    atomic_write(path, json.dumps(record, indent=2).encode())
    return path


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it: ``path`` is whole, old or new."""
    atomic.write_bytes(path, data)
