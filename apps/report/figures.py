"""The paper's figures from episode records, as PNG (matplotlib, Agg): 1-2 errors, 3 throughput vs energy, and
the SDNN's synaptic operations per Lava step. Figure 4 (the final pose) is ``render``'s.

Every figure is drawn from the records alone (``episodes.jsonl``), so ``neuroflyer eval --report-only`` redraws
them without flying again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.apps.report import paper
from neuroflyer.apps.report.metrics import band95
from neuroflyer.apps.report.store import decode
from neuroflyer.apps.report.tables import TASK_ORDER, platform
from neuroflyer.atomic import atomic_path

DPI = 100
ERROR_FIGSIZE = (11.0, 4.2)
"""Figures 1, 2 and the synops figure: one panel per task (inches; x DPI gives the PNG's pixels)."""
SCATTER_FIGSIZE = (12.0, 5.5)
"""Figure 3."""
COLORS = {
    "pd": "#7f7f7f",
    "torch": "#1f77b4",
    "emulator": "#ff7f0e",
    "lava-cpu": "#2ca02c",
    "loihi2": "#d62728",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _groups(records: list[dict]) -> dict[tuple[str, str, str], list[dict]]:
    groups: dict = {}
    for r in records:
        if r["complete"]:
            groups.setdefault((r["backend"], r["task"], r.get("label", "")), []).append(r)
    return groups


def _tasks(records: list[dict]) -> list[str]:
    tasks = {r["task"] for r in records}
    return [t for t in TASK_ORDER if t in tasks] + sorted(tasks - set(TASK_ORDER))


def _name(backend: str, label: str, device: str) -> str:
    return platform(backend, device) + (f" [{label}]" if label else "")


def error_figure(records: list[dict], series: str, ylabel: str, path: Path, device: str = "cpu") -> Path:
    """Figures 1-2: an error against time per backend, mean and 95 % band over the episodes, a panel per task."""
    plt = _plt()
    tasks = _tasks(records)
    fig, axes = plt.subplots(1, max(len(tasks), 1), figsize=ERROR_FIGSIZE, dpi=DPI, squeeze=False)
    groups = _groups(records)
    for ax, task in zip(axes[0], tasks, strict=False):
        lows = []
        for (backend, gtask, label), rs in groups.items():
            if gtask != task:
                continue
            x = np.stack([decode(r["series"][series]) for r in rs])
            dt = rs[0]["env"]["control_dt"]
            t = dt * np.arange(1, x.shape[1] + 1)
            mean, lo, hi = band95(x)
            color = COLORS.get(backend)
            ax.plot(t, mean, color=color, lw=1.6, label=f"{_name(backend, label, device)} (n={len(rs)})")
            floor = max(mean.min(), 1e-9) / 10  # a band reaching 0 runs off the log axis's bottom edge
            ax.fill_between(t, np.maximum(lo, floor), np.maximum(hi, floor), color=color, alpha=0.25, lw=0)
            lows.append(mean.min())
        ax.set_yscale("log")
        if lows:
            ax.set_ylim(bottom=0.5 * max(min(lows), 1e-9))
        ax.set_title(f"{task}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{ylabel} against time: mean and 95 % confidence band of the mean", fontsize=11)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    return path


def throughput_energy_figure(results: list[dict], path: Path, device: str = "cpu") -> Path:
    """Figure 3: throughput against energy per inference, ours (total and dynamic) beside the paper's points."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=SCATTER_FIGSIZE, dpi=DPI)
    markers = {"random": "o", "undock": "s"}
    for r in results:
        thr = r.get("throughput_inferences_per_s")
        if thr is None:
            continue
        color, marker = COLORS.get(r["backend"]), markers.get(r["task"], "D")
        kind = r.get("energy_source", "").split(":")[0]
        for key, filled in (("energy_j_per_inference", True), ("dynamic_energy_j_per_inference", False)):
            e = r.get(key)
            if e is None:
                continue
            ax.errorbar(
                e["mean"],
                thr["mean"],
                xerr=e["sd"],
                yerr=thr["sd"],
                fmt=marker,
                color=color,
                mfc=color if filled else "none",
                ms=7,
                capsize=2,
                label=f"{_name(r['backend'], r.get('label', ''), device)}, {r['task']}, "
                f"{'total' if filled else 'dynamic'} ({kind})",
            )
    for (name, task), values in paper.TABLE2.items():
        (total, _), (dynamic, _), _, (thr, thr_sd), _ = values
        color = "#000000" if name.startswith("GPU") else "#9467bd"
        for e, filled in ((total, True), (dynamic, False)):
            ax.errorbar(
                e,
                thr,
                yerr=thr_sd,
                fmt="*",
                ms=11,
                color=color,
                mfc=color if filled else "none",
                label=f"paper: {name}, {task}, {'total' if filled else 'dynamic'} (measured)",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("energy per inference [J]")
    ax.set_ylabel("throughput [inferences/s]")
    ax.set_title("Throughput against energy per inference (filled: total, hollow: dynamic)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.subplots_adjust(left=0.08, right=0.6, top=0.93, bottom=0.1)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    return path


def synops_figure(records: list[dict], path: Path, device: str = "cpu") -> Path | None:
    """The SDNN's synaptic operations per Lava step against time (mean and 95 % band), and the dense MACs."""
    with_series = [r for r in records if "synops_per_lava_step" in r["series"]]
    groups = _groups(with_series)
    if not groups:
        return None
    plt = _plt()
    tasks = [t for t in _tasks(records) if any(k[1] == t for k in groups)]
    fig, axes = plt.subplots(1, len(tasks), figsize=ERROR_FIGSIZE, dpi=DPI, squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        dense = None
        for (backend, gtask, label), rs in groups.items():
            if gtask != task:
                continue
            x = np.stack([decode(r["series"]["synops_per_lava_step"]).astype(np.float64) for r in rs])
            k = x.shape[1] // max(len(decode(rs[0]["series"]["position_error_m"])), 1)
            t = rs[0]["env"]["control_dt"] / max(k, 1) * np.arange(x.shape[1])
            color = COLORS.get(backend)
            name = _name(backend, label, device)
            ax.plot(t, x.mean(axis=0), color=color, lw=0.5, alpha=0.45, label=f"{name}: per Lava step")
            # Activity comes in bursts on the step after each new observation; a control step's mean reads better.
            per_control = x[:, : x.shape[1] // k * k].reshape(len(rs), -1, k).mean(axis=2)
            mean, lo, hi = band95(per_control)
            tc = rs[0]["env"]["control_dt"] * np.arange(per_control.shape[1])
            ax.plot(tc, mean, color=color, lw=1.6, label=f"{name}: mean over each control step (n={len(rs)})")
            ax.fill_between(tc, np.maximum(lo, 0), hi, color=color, alpha=0.25, lw=0)
            dense = rs[0]["activity"].get("dense_macs_per_inference", dense)
        if dense:
            ax.axhline(dense, color="k", ls="--", lw=1, label=f"dense ANN: {dense:.0f} MACs per evaluation")
        ax.set_yscale("symlog", linthresh=10)
        ax.set_ylim(bottom=0, top=(dense or 1e3) * 30)  # headroom above the dense line for the legend
        ax.set_title(task)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("synaptic operations per Lava step")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(
        "SDNN synaptic operations per Lava step (counted by the bit-exact emulator replay)", fontsize=11
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    return path
