"""The report directory: checked before any work, episodes appended as they finish, nothing of the user's touched.

Layout of ``DIR``::

    run.json          what was asked (backends, tasks, seeds, dynamics, files), and which files the report wrote
    episodes.jsonl    one JSON record per finished episode, appended and flushed as each one finishes
    results.json, trajectories.npz, table*.md/csv, report.md, figures/*.png   written from episodes.jsonl

A directory that already holds a report is refused unless the caller overwrites it (only the files a report
writes are removed, those ``run.json`` lists) or resumes it (episodes already recorded are not flown again).
The directory is locked for the run (``neuroflyer.folder_lock``) before anything in it is read or removed, so
a second run into it is refused; every file but ``episodes.jsonl`` is written whole (``neuroflyer.atomic``).
"""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path

import numpy as np

from neuroflyer import atomic, paths
from neuroflyer.folder_lock import lock_folder
from neuroflyer.paths import OutputPathError

MANIFEST = "run.json"
EPISODES = "episodes.jsonl"
REPORT_FILES = (
    "results.json",
    "trajectories.npz",
    "table1_pose.md",
    "table1_pose.csv",
    "table2_energy.md",
    "table2_energy.csv",
    "report.md",
)
"""Files every report writes (figures are listed in run.json as they are written)."""


OutputError = OutputPathError
"""An output path that cannot be used; found before anything flies."""


KINDS = {".json": paths.JSON, ".jsonl": paths.JSON, ".npz": paths.NPZ, ".png": paths.PNG}
"""The kind of each report file by its name (the rest: text)."""


def check_output_dir(
    out: Path,
    overwrite: bool = False,
    resume: bool = False,
    inputs: tuple = (),
    allow_package_data: bool = False,
) -> Path:
    """Make sure ``out`` can take a report: create it, lock it for this run, and refuse to clobber anything.

    Raises:
        OutputError: ``out`` or a parent is a file, it cannot be created or written, it lies in the package's
            data (without ``allow_package_data``), it already holds a report (without ``overwrite`` or
            ``resume``), or one of the report's files there is not a writable file of its kind or is one of
            ``inputs`` (``(what, path)`` pairs).
        FolderBusyError: another run holds ``out``.
    """
    out = paths.check_output(
        out, "output directory", inputs=inputs, allow_package_data=allow_package_data, folder=True
    )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write to output directory {out}: {exc.strerror or exc}") from exc
    lock_folder(out, "output directory")
    ours = [name for name in (MANIFEST, EPISODES, *REPORT_FILES) if (out / name).exists()]
    if ours and not (overwrite or resume):
        raise OutputError(
            f"{out} already holds a report ({', '.join(ours)}); pass --overwrite to replace it or --resume to "
            "finish it"
        )
    for name in (MANIFEST, EPISODES, *REPORT_FILES, "figures"):
        path = out / name
        why = paths.in_the_way(path, folder=name == "figures")  # links are not followed, FIFOs not opened
        if why is not None:
            raise OutputError(f"{path} is in the way: it {why} (nothing is written through it; remove it)")
        if not path.exists():
            continue
        if not os.access(path, os.W_OK):
            raise OutputError(
                f"{path} is in the way: it is not a writable {'folder' if name == 'figures' else 'file'}"
            )
        if name != "figures":
            paths.check_output(path, "report file", KINDS.get(path.suffix, paths.TEXT), inputs, True)
    for path in sorted((out / "figures").glob("*.png")) if (out / "figures").is_dir() else ():
        why = paths.in_the_way(path)  # a figure is written over its old self: it must be a plain file too
        if why is not None:
            raise OutputError(f"{path} is in the way: it {why} (nothing is written through it; remove it)")
    return out


def clear_report(out: Path) -> None:
    """Remove what an earlier report wrote here (its files and listed figures), and nothing else."""
    manifest = read_manifest(out) or {}
    for name in (MANIFEST, EPISODES, *REPORT_FILES, *manifest.get("report_files", [])):
        path = out / name
        if path.is_file() and path.resolve().is_relative_to(out.resolve()):
            path.unlink()


def read_manifest(out: Path) -> dict | None:
    try:
        return json.loads(paths.read_regular(out / MANIFEST))
    except (OSError, ValueError):
        return None


def write_manifest(out: Path, manifest: dict) -> None:
    write_atomic(out / MANIFEST, json.dumps(clean(manifest), indent=2))


def write_atomic(path: Path, text: str) -> None:
    """Write through a temporary file and a rename, so a crash never leaves half a file."""
    atomic.write_text(path, text)


class EpisodeLog:
    """``episodes.jsonl``: each record is one line ending in a newline, written and flushed in one write as
    soon as its episode finishes.

    Reading takes only complete lines: a torn last line (a kill or a full disk during a write) is ignored, a
    complete line that is not a record (an old run's append onto a torn line) is dropped, and of an episode
    recorded twice (two runs into one folder before it was locked) the first complete record is kept (a
    partial record counts only while no complete one exists). ``dropped`` says what the last read left out.
    """

    def __init__(self, out: Path):
        self.path = Path(out) / EPISODES
        self.dropped = {"duplicates": 0, "unreadable": 0, "torn_bytes": 0}
        """What the last ``read`` left out: duplicate records, unreadable lines, bytes of a torn last line."""

    def append(self, records: list[dict]) -> None:
        if not records:
            return
        data = "".join(json.dumps(clean(record)) + "\n" for record in records)
        atomic.append_record(self.path, data.encode())

    def _lines(self) -> tuple[list[bytes], int]:
        try:
            raw = paths.read_regular(self.path)
        except FileNotFoundError:
            return [], 0
        except OSError as exc:
            raise OutputError(f"cannot read {self.path}: {exc.strerror or exc}") from exc
        whole, _, torn = raw.rpartition(b"\n")
        return (whole.split(b"\n") if whole or raw.startswith(b"\n") else []), len(torn)

    def _kept(self) -> list[tuple[bytes, dict]]:
        lines, torn = self._lines()
        kept: dict[tuple, tuple[bytes, dict]] = {}
        duplicates = unreadable = 0
        for line in lines:
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                key = episode_key(record)
            except (ValueError, KeyError, TypeError):
                unreadable += 1
                continue
            if key not in kept:
                kept[key] = (line, record)
            elif not kept[key][1]["complete"]:
                kept[key] = (line, record)  # a stopped flight's partial record, flown again since
            else:
                duplicates += 1
        self.dropped = {"duplicates": duplicates, "unreadable": unreadable, "torn_bytes": torn}
        return list(kept.values())

    def read(self) -> list[dict]:
        """Every episode once, in the order first recorded (see the class docstring)."""
        return [record for _, record in self._kept()]

    def repair(self) -> str | None:
        """Rewrite the file (atomically) without what ``read`` leaves out, so that appends start on a fresh
        line; returns a sentence saying what was dropped (None: the file was whole)."""
        kept = self._kept()
        d = self.dropped
        if not any(d.values()):
            return None
        atomic.write_bytes(self.path, b"".join(line + b"\n" for line, _ in kept))
        said = []
        if d["duplicates"]:
            said.append(f"{d['duplicates']} duplicate record(s) (the first of each episode kept)")
        if d["unreadable"]:
            said.append(f"{d['unreadable']} unreadable line(s)")
        if d["torn_bytes"]:
            said.append(f"a torn last line ({d['torn_bytes']} bytes, its episode is flown again)")
        return f"{self.path}: dropped {', '.join(said)}"


def episode_key(record: dict) -> tuple:
    """What makes an episode the same one: backend, task, condition label and seed."""
    return (record["backend"], record["task"], record.get("label", ""), int(record["seed"]))


def encode(array) -> dict:
    """A numpy array as JSON: dtype, shape and its bytes in base64 (exact and about 6x smaller than a list)."""
    a = np.ascontiguousarray(array)
    return {"dtype": str(a.dtype), "shape": list(a.shape), "b64": base64.b64encode(a.tobytes()).decode()}


def decode(obj: dict) -> np.ndarray:
    raw = base64.b64decode(obj["b64"])
    return np.frombuffer(raw, dtype=np.dtype(obj["dtype"])).reshape(obj["shape"]).copy()


def clean(obj):
    """JSON-safe: numpy scalars and arrays as Python values, NaN and inf as None (results.json stays strict)."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj
