"""Tables I (pose) and II (energy, latency, throughput, EDP) in the paper's layout, as Markdown and CSV.

Our rows come first in each task, the paper's rows after them, labelled ``paper:``. Columns the paper has keep
its order and units; columns it lacks (success, the 2 x step latency, synaptic ops, the energy source) follow.
"""

from __future__ import annotations

import csv
import io
import textwrap

from neuroflyer.apps.report import paper

PLATFORMS = {
    "pd": "PD baseline (CPU)",
    "torch": "ANN, torch ({device})",
    "emulator": "SDNN, emulator (CPU)",
    "lava-cpu": "SDNN, Lava Loihi2SimCfg (CPU)",
    "loihi2": "SDNN, Lava on Loihi 2",
}
TASK_ORDER = ("random", "undock")
"""The paper's row order."""

TABLE1_COLUMNS = (
    ("RMSE Position [m]", "rmse_position_m_axis_mean"),
    ("Final Position [m]", "final_position_m_axis_mean"),
    ("RMSE Orientation [deg]", "rmse_orientation_deg_axis_mean"),
    ("Final Orientation [deg]", "final_orientation_deg_axis_mean"),
    ("Success [%]", "success_rate"),
)
TABLE2_COLUMNS = (
    ("Total Energy/inf [J]", "energy_j_per_inference"),
    ("Dynamic Energy/inf [J]", "dynamic_energy_j_per_inference"),
    ("Latency/inf [ms]", "latency_ms_per_inference"),
    ("Throughput [inf/s]", "throughput_inferences_per_s"),
    ("EDP/inf [mJs]", "edp_mjs_per_inference"),
    ("Latency 2x step [ms]", "latency_ms_paper_2x_step"),
    ("Synops/inf", "synops_per_inference"),
)
TABLE1_NOTE = (
    "Mean ± 1 SD over the episodes (seeds). Pose errors in the paper's convention: per-axis absolute errors "
    "(final) or per-axis RMSE (over the 200 control steps), averaged over x, y and z; orientation as the "
    "body-frame rotation vector's components in degrees. Success: within 2 cm and 1° (Euclidean) at the end. "
    "Rows labelled `paper:` are Table I of {paper}, flown in Isaac Lab; ours in MuJoCo."
)
TABLE2_NOTE = (
    "One inference is one action (K Lava steps for an SDNN). Latency/inf: our batched backends are timed at "
    "batch 1 on each episode's observations; Lava rows are the closed loop's wall time per Lava step × K on "
    "this machine's CPU. `Latency 2x step` is the paper's Loihi convention (2 × time per Lava step). "
    "Throughput = 1 / latency. EDP = energy × latency. **Energy source** says where each energy figure comes "
    "from: `measured:<meter>` was read from a meter, `estimate:<model>` is the operation-count model of "
    "`neuroflyer.netx.energy_model` (Loihi per-op energies and static power for the SDNN, 45 nm MACs "
    "for the ANN, whose static part is not modelled: its total is left blank). The paper's figures are "
    "measured board and GPU energy, dominated by static power and host I/O; the op-count estimates count "
    "only the network's own operations, so the two differ by orders of magnitude and are not comparable."
)


def platform(backend: str, device: str = "cpu") -> str:
    return PLATFORMS.get(backend, backend).format(device="GPU" if device == "cuda" else "CPU")


def fmt(value: float | None, like: float | None = None) -> str:
    """A number as the paper prints it (3 decimals), in 3 significant digits when that would hide it.

    ``like``: format as that number would be (an SD takes its mean's style, so a cell reads as one).
    """
    if value is None:
        return "–"
    ref = abs(value if like is None else like)
    if ref >= 100:
        return f"{value:.1f}"
    if ref == 0 or ref >= 1e-2:
        return f"{value:.3f}"
    return f"{value:.2e}" if value else "0"


def mean_sd(mean: float, sd: float) -> str:
    if abs(sd) < 1e-9 * abs(mean):  # float noise of identical episodes, not a spread
        sd = 0.0
    return f"{fmt(mean)} ± {fmt(sd, like=mean)}"


def _ordered(results: list[dict]) -> list[str]:
    tasks = {r["task"] for r in results}
    return [t for t in TASK_ORDER if t in tasks] + sorted(tasks - set(TASK_ORDER))


def _label(result: dict, device: str) -> str:
    name = platform(result["backend"], device)
    return f"{name} [{result['label']}]" if result.get("label") else name


def table_rows(results: list[dict], which: int, device: str = "cpu") -> list[dict]:
    """Rows of Table I (``which=1``) or II as dicts: platform, source, task, then (mean, sd) per column."""
    columns = TABLE1_COLUMNS if which == 1 else TABLE2_COLUMNS
    ref = paper.TABLE1 if which == 1 else paper.TABLE2
    rows = []
    for task in _ordered(results):
        for r in (r for r in results if r["task"] == task):
            row = {"platform": _label(r, device), "source": "this work", "task": task}
            for title, key in columns:
                s = r.get(key)
                scale = 100.0 if key == "success_rate" else 1.0
                row[title] = None if s is None else (s["mean"] * scale, s["sd"] * scale)
            if which == 2:
                row["Energy source"] = r.get("energy_source", "none")
            rows.append(row)
        for (name, ptask), values in ref.items():
            if ptask != task:
                continue
            row = {"platform": f"paper: {name}", "source": paper.PAPER, "task": task}
            for (title, _), v in zip(columns, [*values, *([None] * len(columns))], strict=False):
                row[title] = v
            if which == 2:
                row["Energy source"] = paper.ENERGY_SOURCE[name]
            rows.append(row)
    return rows


def markdown(results: list[dict], which: int, device: str = "cpu") -> str:
    columns = TABLE1_COLUMNS if which == 1 else TABLE2_COLUMNS
    titles = [t for t, _ in columns] + (["Energy source"] if which == 2 else [])
    head = ["Platform", "Task", *titles]
    lines = [
        f"**Table {'I' if which == 1 else 'II'}: "
        f"{'pose error' if which == 1 else 'energy, latency, throughput and EDP per inference'} (mean ± SD)**",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---", "---"] + ["---:"] * (len(head) - 2)) + "|",
    ]
    for row in table_rows(results, which, device):
        cells = [row["platform"], row["task"]]
        for title in titles:
            v = row.get(title)
            if isinstance(v, str) or v is None:
                cells.append(v or "–")
            elif row["source"] == paper.PAPER:
                cells.append(f"{v[0]:.3f} ± {v[1]:.3f}")  # as the paper prints them
            else:
                cells.append(mean_sd(*v))
        lines.append("| " + " | ".join(cells) + " |")
    note = TABLE1_NOTE.format(paper=paper.PAPER) if which == 1 else TABLE2_NOTE
    return "\n".join([*lines, "", textwrap.fill(note, width=110, break_on_hyphens=False), ""])


def csv_text(results: list[dict], which: int, device: str = "cpu") -> str:
    columns = TABLE1_COLUMNS if which == 1 else TABLE2_COLUMNS
    buf = io.StringIO()
    writer = csv.writer(buf)
    head = ["platform", "source", "task"]
    for title, _ in columns:
        head += [f"{title} mean", f"{title} sd"]
    if which == 2:
        head.append("energy source")
    writer.writerow(head)
    for row in table_rows(results, which, device):
        line = [row["platform"], row["source"], row["task"]]
        for title, _ in columns:
            v = row.get(title)
            line += ["", ""] if v is None else [repr(float(v[0])), repr(float(v[1]))]
        if which == 2:
            line.append(row["Energy source"])
        writer.writerow(line)
    return buf.getvalue()
