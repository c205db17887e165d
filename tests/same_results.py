"""Two runs' output files compared apart from wall-clock figures: what ``--workers`` must not change."""

from __future__ import annotations

import json
from pathlib import Path

WALL_CLOCK = ("latency", "throughput", "edp_", "ms_per_")
"""Key fragments of figures measured by the clock (and keys ending in ``_s``, seconds): they differ run to run."""


def _timed(key: str) -> bool:
    return any(part in key for part in WALL_CLOCK) or key.endswith("_s")


def strip_timing(value):
    """``value`` without the keys of wall-clock figures (``timing`` blocks dropped whole)."""
    if isinstance(value, dict):
        return {k: strip_timing(v) for k, v in value.items() if k != "timing" and not _timed(k)}
    if isinstance(value, list):
        return [strip_timing(v) for v in value]
    return value


def episodes(folder: Path) -> list[dict]:
    """The records of ``folder/episodes.jsonl`` in file order, wall-clock figures stripped."""
    lines = (Path(folder) / "episodes.jsonl").read_text().splitlines()
    return [strip_timing(json.loads(line)) for line in lines if line.strip()]


def results(folder: Path, name: str = "results.json"):
    return strip_timing(json.loads((Path(folder) / name).read_text()))
