"""The report directory: checked before any work, episodes appended as they finish, nothing of the user's touched.

Layout of ``DIR``::

    run.json          what was asked (backends, tasks, seeds, dynamics, files), and which files the report wrote
    episodes.jsonl    one JSON record per finished episode, appended and flushed as each one finishes
    results.json, trajectories.npz, table*.md/csv, report.md, figures/*.png   written from episodes.jsonl

A directory that already holds a report is refused unless the caller overwrites it (only the files a report
writes are removed, those ``run.json`` lists) or resumes it (episodes already recorded are not flown again).
"""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path

import numpy as np

from neuroflyer.paths import OutputPathError
from neuroflyer.paths import check_output_dir as neuroflyer_check_output_dir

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


def check_output_dir(out: Path, overwrite: bool = False, resume: bool = False) -> Path:
    """Make sure ``out`` can take a report: create it, prove it writable, and refuse to clobber a report.

    Raises:
        OutputError: ``out`` or a parent is a file, it cannot be created or written, it already holds a report
            (without ``overwrite`` or ``resume``), or one of the report's files there is not a writable file.
    """
    out = neuroflyer_check_output_dir(out, "output directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write to output directory {out}: {exc.strerror or exc}") from exc
    ours = [name for name in (MANIFEST, EPISODES, *REPORT_FILES) if (out / name).exists()]
    if ours and not (overwrite or resume):
        raise OutputError(
            f"{out} already holds a report ({', '.join(ours)}); pass --overwrite to replace it or --resume to "
            "finish it"
        )
    for name in (MANIFEST, EPISODES, *REPORT_FILES, "figures"):
        path = out / name
        if not path.exists():
            continue
        is_ok = path.is_dir() if name == "figures" else path.is_file()
        if not is_ok or not os.access(path, os.W_OK):
            raise OutputError(
                f"{path} is in the way: it is not a writable {'folder' if name == 'figures' else 'file'}"
            )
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
        return json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        return None


def write_manifest(out: Path, manifest: dict) -> None:
    write_atomic(out / MANIFEST, json.dumps(clean(manifest), indent=2))


def write_atomic(path: Path, text: str) -> None:
    """Write through a temporary file and a rename, so a crash never leaves half a file."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class EpisodeLog:
    """``episodes.jsonl``: each record is one line, flushed to disk as soon as its episode finishes."""

    def __init__(self, out: Path):
        self.path = Path(out) / EPISODES

    def append(self, records: list[dict]) -> None:
        if not records:
            return
        with self.path.open("a") as f:
            for record in records:
                f.write(json.dumps(clean(record)) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def read(self) -> list[dict]:
        """Every record; a last line cut short by a kill is skipped, and a later record of a key wins."""
        if not self.path.exists():
            return []
        records: dict[tuple, dict] = {}
        for line in self.path.read_text().splitlines():
            try:
                record = json.loads(line)
            except ValueError:
                continue
            records[episode_key(record)] = record
        return list(records.values())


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
