"""The run directory: what may be written into it, its config files, and checkpoints written whole or not at all."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from neuroflyer.errors import NeuroflyerError
from neuroflyer.paths import check_output_dir

_CHECKPOINT = re.compile(r"model_(\d+)\.pt")


class RunDirError(NeuroflyerError, ValueError):
    """An output directory a training run cannot use."""


def checkpoint_path(out_dir: Path, iteration: int) -> Path:
    """rsl-rl's name for the checkpoint of a finished iteration."""
    return out_dir / f"model_{iteration}.pt"


def check(out_dir: Path, first_iteration: int, resuming: bool) -> None:
    """Check that ``out_dir`` is, or can be made, a writable directory without checkpoints this run would overwrite.

    A fresh run needs a directory without checkpoints; a resumed run may share its directory with the run it
    continues, as long as no checkpoint from ``first_iteration`` on is already there.
    """
    check_output_dir(out_dir, "run directory (--out)")
    names = [p.name for p in out_dir.iterdir()] if out_dir.is_dir() else []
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
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
