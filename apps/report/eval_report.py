"""Write the report directory from episode records: results.json, trajectories.npz, the tables, the figures.

Everything here is computed from the records alone, so the same call serves a finished run, a run stopped
half-way (it reports what finished) and ``--report-only`` (redraw from ``episodes.jsonl``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from neuroflyer.apps.report import figures, paper, render, tables
from neuroflyer.apps.report.aggregate import aggregate
from neuroflyer.apps.report.store import (
    REPORT_FILES,
    clean,
    decode,
    read_manifest,
    write_atomic,
    write_manifest,
)
from neuroflyer.atomic import atomic_path
from neuroflyer.netx import energy_model

FIGURES = {
    "fig1": "figures/fig1_position_error.png",
    "fig2": "figures/fig2_orientation_error.png",
    "fig3": "figures/fig3_throughput_vs_energy.png",
    "fig4": "figures/fig4_final_pose_undock.png",
    "synops": "figures/fig5_synops_per_lava_step.png",
}


def write_report(
    out: Path, records: list[dict], config: dict, figures_on: bool = True, gl_backends=render.GL_BACKENDS
) -> dict:
    """Write every report file into ``out`` from ``records`` (all of them: complete and partial).

    ``gl_backends``: OpenGL backends tried for MuJoCo's renderer in Figure 4, in order (empty: matplotlib).

    Returns:
        ``{"results": [...], "files": [...], "figure4_renderer": ...}``.
    """
    out = Path(out)
    device = config.get("device", "cpu")
    results = aggregate(records)
    complete = [r for r in records if r["complete"]]
    written = list(REPORT_FILES)
    renderer = None
    if figures_on:
        (out / "figures").mkdir(exist_ok=True)
        made = _figures(out, complete, results, device, gl_backends)
        renderer = made.pop("renderer", None)
        written += list(made.values())
    doc = {
        "schema": 1,
        "config": config,
        "conventions": {
            "inference": "one action: K Lava steps for an SDNN (steps_per_control), one forward pass for the ANN",
            "stats": "mean, SD (ddof=1) and median over complete episodes",
            "latency": "batched backends: batch-1 timing pass; Lava: wall time per Lava step x K",
            "paper_latency": "latency_ms_paper_2x_step = 2 x time per Lava step (the paper's Loihi convention)",
            "settling_time_s": "an episode that never settles counts as the episode length; see not_settled",
        },
        "energy_model": energy_model.model_card(),
        "paper": {"source": paper.PAPER, "table1": _paper(paper.TABLE1), "table2": _paper(paper.TABLE2)},
        "figure4_renderer": renderer,
        "results": results,
    }
    write_atomic(out / "results.json", json.dumps(clean(doc), indent=2))
    _trajectories(out / "trajectories.npz", complete)
    for which, stem in ((1, "table1_pose"), (2, "table2_energy")):
        write_atomic(out / f"{stem}.md", tables.markdown(results, which, device))
        write_atomic(out / f"{stem}.csv", tables.csv_text(results, which, device))
    write_atomic(out / "report.md", _report_md(out, results, records, device, renderer, written))
    manifest = read_manifest(out) or {}
    write_manifest(out, {**manifest, "report_files": written})
    return {"results": results, "files": written, "figure4_renderer": renderer}


def publish(out: Path, dest: Path) -> list[Path]:
    """Copy the small files of a report (tables, results.json, report.md, figures) to ``dest`` (e.g. docs/)."""
    manifest = read_manifest(out) or {}
    copied = []
    for name in manifest.get("report_files", REPORT_FILES):
        if name == "trajectories.npz" or not (out / name).is_file():
            continue
        target = Path(dest) / name
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(target) as tmp:
            shutil.copyfile(out / name, tmp)
        copied.append(target)
    return copied


def _paper(table: dict) -> list[dict]:
    return [{"platform": p, "task": t, "values_mean_sd": v} for (p, t), v in table.items()]


def _figures(out: Path, complete: list[dict], results: list[dict], device: str, gl_backends) -> dict:
    made: dict = {}
    if not complete:
        return made
    for key, series, label in (
        ("fig1", "position_error_m", "distance to goal [m]"),
        ("fig2", "orientation_error_deg", "angle to goal attitude [deg]"),
    ):
        figures.error_figure(complete, series, label, out / FIGURES[key], device)
        made[key] = FIGURES[key]
    figures.throughput_energy_figure(results, out / FIGURES["fig3"], device)
    made["fig3"] = FIGURES["fig3"]
    panels = render.panels_from_records(complete, device)
    renderer = render.final_pose_figure(panels, out / FIGURES["fig4"], gl_backends)
    if renderer is not None:
        made["fig4"], made["renderer"] = FIGURES["fig4"], renderer
    if figures.synops_figure(complete, out / FIGURES["synops"], device) is not None:
        made["synops"] = FIGURES["synops"]
    return made


def _trajectories(path: Path, complete: list[dict]) -> None:
    """Per-step errors of every complete episode: ``backend/task[/label]/<series>`` arrays of (episodes, T)."""
    arrays: dict[str, np.ndarray] = {}
    groups: dict[str, list[dict]] = {}
    for r in complete:
        key = "/".join([r["backend"], r["task"], *([r["label"]] if r.get("label") else [])])
        groups.setdefault(key, []).append(r)
    for key, rs in groups.items():
        rs = sorted(rs, key=lambda r: r["seed"])
        arrays[f"{key}/seeds"] = np.array([r["seed"] for r in rs], dtype=np.int64)
        arrays[f"{key}/control_dt"] = np.array(rs[0]["env"]["control_dt"])
        for name in sorted({n for r in rs for n in r["series"]}):
            have = [r for r in rs if name in r["series"]]
            arrays[f"{key}/{name}"] = np.stack([decode(r["series"][name]) for r in have])
            if len(have) < len(rs):  # the synops series is kept for the first seeds only
                arrays[f"{key}/{name}_seeds"] = np.array([r["seed"] for r in have], dtype=np.int64)
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **arrays)


def _report_md(out: Path, results, records, device, renderer, written) -> str:
    partial = [r for r in records if not r["complete"]]
    lines = ["# Evaluation report", ""]
    if partial:
        names = ", ".join(f"{r['backend']} {r['task']} seed {r['seed']}" for r in partial[:10])
        lines += [
            f"**Partial run:** {len(partial)} episode(s) stopped before the end and are not in the statistics "
            f"({names}).",
            "",
        ]
    lines += [tables.markdown(results, 1, device), "", tables.markdown(results, 2, device), ""]
    lines += ["## Figures", ""]
    for name in written:
        if name.endswith(".png"):
            lines.append(f"![{Path(name).stem}]({name})")
    if renderer is not None:
        how = (
            "MuJoCo's renderer through " + renderer.split(":")[1]
            if renderer.startswith("mujoco")
            else ("a matplotlib 3-D drawing (no OpenGL backend worked for MuJoCo's renderer)")
        )
        lines += ["", f"Figure 4 was drawn with {how}."]
    return "\n".join(lines) + "\n"
