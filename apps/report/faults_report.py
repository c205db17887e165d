"""The fault sweep's table and figure (``neuroflyer eval --faults``, ``neuroflyer.apps.faults``), from its rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.atomic import atomic_path

TARGETS = (("weight", 100), ("state", 10), ("drop", 0.05), ("dead", 0.05))
"""The cases in which the mitigated SDNN must keep the target success."""
UNITS = {
    "weight": "flips / episode",
    "threshold": "flips / episode",
    "state": "flips / episode",
    "drop": "fraction of messages lost",
    "dead": "fraction of hidden neurons",
    "stuck": "fraction of hidden neurons (held at 1.0)",
    "core": "neurons of one layer",
}


def _variants(result: dict) -> list[str]:
    return list(dict.fromkeys(r["variant"] for r in result["rows"]))


def _rows(result: dict, kind: str, variant: str) -> list[dict]:
    return sorted(
        (r for r in result["rows"] if r["kind"] == kind and r["variant"] == variant), key=lambda r: r["rate"]
    )


def first_below(result: dict, kind: str, variant: str) -> tuple[float | None, float | None]:
    """(the largest rate swept with success >= target below every failing one, the first rate below it)."""
    held, target = None, result["target"]
    for r in _rows(result, kind, variant):
        if r["success"] < target:
            return held, r["rate"]
        held = r["rate"]
    return held, None


def _cell(r: dict | None) -> str:
    return "–" if r is None else f"{100 * r['success']:.0f} %, {r['median_final_cm']:.3f} cm"


def markdown(result: dict, figure_name: str = "faults.png") -> str:
    variants, kinds = _variants(result), result["kinds"]
    seeds = result["seeds"]
    lines = [
        "# Hardware faults: the ANN and the SDNN, with and without mitigations",
        "",
        f"Written by `neuroflyer eval --faults` over {len(seeds)} held-out random goals per row (seeds "
        f"{seeds[0]}-{seeds[-1]}), fault seed {result['fault_seed']}; the SDNN on the bit-exact emulator "
        "(the Lava graph agrees bit for bit under one schedule: `tests/processes/test_sdnn_faults.py`). The fault "
        "models are `neuroflyer.netx.faults`' (its docstring), the mitigations `neuroflyer.netx.fault_controller`'s: "
        "state scrub every 10 control steps (1 s) with the start's pre-roll, weight scrub (weights and thresholds "
        "from the file) every control step (0.1 s), the output guard (a change beyond 0.76 of the fan limit in "
        "one step held, 3 in a row reset the network), dead-neuron compensation (a dead or stuck hidden neuron "
        "replaced by its mean activation over 16 nominal flights, folded into the next layer's bias; the host "
        "is assumed to know which neurons failed). Success: within 2 cm and 1 degree after 20 s.",
        "",
        f"![success and median final error against the fault rate]({figure_name})",
        "",
        f"## Where success drops below {100 * result['target']:.0f} %",
        "",
        "The first swept rate below the target (in brackets: the largest that holds); `>` all rates swept hold.",
        "",
        "| fault | unit | " + " | ".join(variants) + " |",
        "|---|---|" + "---:|" * len(variants),
    ]
    for kind in kinds:
        cells = []
        for v in variants:
            held, below = first_below(result, kind, v)
            if below is None:
                cells.append(f"> {held:g}" if held is not None else "–")
            else:
                cells.append(f"{below:g} ({held:g})" if held is not None else f"{below:g}")
        lines.append(f"| {kind} | {UNITS[kind]} | " + " | ".join(cells) + " |")
    lines += ["", "## The targets (the SDNN with every mitigation)", ""]
    lines += ["| fault | rate | ANN | SDNN | SDNN + all | met |", "|---|---:|---:|---:|---:|---|"]
    best = "SDNN + all"
    for kind, rate in TARGETS:
        if kind not in kinds:
            continue
        plain = _find(result, kind, rate, "SDNN")
        mitigated = _find(result, kind, rate, best)
        met = mitigated is not None and mitigated["success"] >= result["target"]
        ann = _find(result, kind, rate, "ANN")
        verdict = "met" if met else "MISSED"
        lines.append(
            f"| {kind} | {rate:g} | {_cell(ann)} | {_cell(plain)} | {_cell(mitigated)} | {verdict} |"
        )
    lines += [
        "",
        "Dead, stuck and core faults hit the same neurons in the ANN and the SDNN (one draw from the same seed). No "
        "scrub brings back a neuron that never sends: where the ANN with the same dead neurons misses the target "
        "too, the loss is the trained network's lack of redundancy, not the chip's arithmetic. A stuck neuron "
        "is held at 1.0 in its own network's activation units, which the conversion rescales, so the two "
        "networks' stuck rows are not one fault.",
    ]
    bits, episode_s = result.get("bits"), result.get("episode_s")
    if bits and episode_s:
        per_hour = [f"{k} {3600.0 / (n * episode_s):.2g} ({n} bits)" for k, n in bits.items() if k in kinds]
        lines += ["", "One flip per episode is, per bit per hour of flight: " + ", ".join(per_hour) + "."]
    lines += ["", "## Every row: success, median final position error", ""]
    lines += ["| fault | rate | " + " | ".join(variants) + " |", "|---|---:|" + "---:|" * len(variants)]
    lines.append(
        "| none | 0 | " + " | ".join(_cell(_find(result, "nominal", 0.0, v)) for v in variants) + " |"
    )
    for kind in kinds:
        for rate in sorted({r["rate"] for r in result["rows"] if r["kind"] == kind}):
            cells = [_cell(_find(result, kind, rate, v)) for v in variants]
            lines.append(f"| {kind} | {rate:g} | " + " | ".join(cells) + " |")
    lines += ["", "## What the mitigations cost (nominal flight, no faults)", ""]
    lines += [
        "| controller | synaptic ops per action | vs SDNN | Lava steps per action | state scrubs | weight "
        "rewrites |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    base = _find(result, "nominal", 0.0, "SDNN")
    for v in variants[1:]:
        r = _find(result, "nominal", 0.0, v)
        if r is None or base is None:
            continue
        lines.append(
            f"| {v} | {r['synops_per_action']:.0f} | {100 * r['synops_per_action'] / base['synops_per_action']:.0f} % "
            f"| {r['lava_steps_per_action']:.2f} | {r['state_scrubs_per_episode']:.0f} | "
            f"{r['weight_rewrites_per_episode']:.0f} |"
        )
    lines += [
        "",
        "A state scrub costs the pre-roll's P = 8 Lava steps (and the synaptic operations of rebuilding the state "
        "from zero) every 10 control steps: 0.8 Lava steps per action on average, and the scrubbed action itself "
        "waits P + K = 12 Lava steps instead of K = 4. The weight scrub sends no message (it costs the host's "
        "writes: 5248 weights and 128 thresholds per rewrite). The guard is host arithmetic on the action "
        "alone; the compensation writes the biases once per episode. None of them changes the work of a Lava "
        "step on the chip.",
        "",
    ]
    return "\n".join(lines) + "\n"


def _find(result: dict, kind: str, rate: float, variant: str) -> dict | None:
    for r in result["rows"]:
        if r["kind"] == kind and r["variant"] == variant and np.isclose(r["rate"], rate):
            return r
    return None


def figure(result: dict, path: str | Path) -> Path:
    """Success and median final error against the rate, one column per fault kind, one line per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds, variants = result["kinds"], _variants(result)
    fig, axes = plt.subplots(2, len(kinds), figsize=(3.0 * len(kinds), 6.0), squeeze=False)
    for j, kind in enumerate(kinds):
        top, bottom = axes[0, j], axes[1, j]
        for v in variants:
            rows = _rows(result, kind, v)
            if not rows:
                continue
            x = [r["rate"] for r in rows]
            style = "--" if v == "ANN" else "-"
            top.plot(x, [100 * r["success"] for r in rows], style, marker="o", ms=3, label=v)
            bottom.plot(x, [r["median_final_cm"] for r in rows], style, marker="o", ms=3, label=v)
        top.axhline(100 * result["target"], color="k", lw=0.5)
        for ax in (top, bottom):
            ax.set_xscale("log")
            ax.grid(alpha=0.3)
        bottom.set_yscale("log")
        bottom.axhline(2.0, color="k", lw=0.5)
        top.set_title(kind)
        bottom.set_xlabel(UNITS[kind], fontsize=8)
    axes[0, 0].set_ylabel("success (%)")
    axes[1, 0].set_ylabel("median final error (cm)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return Path(path)
