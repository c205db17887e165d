"""The study's report: Table I and the stress table as mean ± SD over training seeds, beside the shipped files.

Each training seed contributes one value per cell: the mean over its held-out episodes (Table I; the paper's
convention, ``apps.report.tables``) or its row's success and median (stress). The study's cell is the mean ± SD
(ddof = 1) of those values over the seeds. The per-seed table gives each seed's median final errors on the
held-out goals, ANN and SDNN, and flags an SDNN that misses ``FINAL_LIMIT`` where its own ANN does not, and
each seed's success at 4 control steps of action delay, SDNN against its own ANN (``DELAY_MARGIN``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from neuroflyer import atomic
from neuroflyer.apps.report.tables import TABLE1_COLUMNS, fmt, mean_sd, platform
from neuroflyer.apps.study_units import SHIPPED, seed_folder
from neuroflyer.envs.stress import CONDITIONS

FINAL_LIMIT = {"final_position_m": 0.001, "final_orientation_deg": 0.1}
"""The project's figure: the SDNN's median final error on held-out goals, 0.1 cm and 0.1 deg."""
DELAY_ROW = next(c for c in CONDITIONS if c.key == "action_delay").titles[1]
"""The stress row at twice the suite's delay (4 control steps), beyond the figure the suite requires."""
DELAY_MARGIN = 0.10
"""The project's figure there: each seed's SDNN within 10 points of its own ANN's success."""
TASKS = ("random", "undock")
ANN, SDNN = "torch", "emulator"


def collect(out: Path, seeds: list[str], with_shipped: bool = True) -> dict:
    """Every finished seed's evaluation and stress results, read from the study folder.

    A seed whose evaluation is missing is listed under ``missing`` and left out of the statistics.
    """
    per_seed, missing = {}, []
    for label in [*seeds, *([SHIPPED] if with_shipped else [])]:
        folder = seed_folder(out, label)
        try:
            results = json.loads((folder / "eval" / "results.json").read_text())
            stress = json.loads((folder / "stress" / "stress.json").read_text())
        except (OSError, ValueError):
            missing.append(label)
            continue
        per_seed[label] = {"eval": _eval_values(results), "stress": _stress_values(stress)}
        per_seed[label]["eval_seeds"] = results["config"]["seeds"]
        per_seed[label]["stress_seeds"] = stress["seeds"]
    trained = [s for s in seeds if s in per_seed]
    return {
        "seeds": trained,
        "missing": missing,
        "per_seed": per_seed,
        "table1": _spread([per_seed[s]["eval"] for s in trained]),
        "stress": _spread([per_seed[s]["stress"] for s in trained]),
        "misses": [m for s in trained for m in _misses(s, per_seed[s]["eval"])],
    }


def _eval_values(results: dict) -> dict:
    """(backend, task) -> {metric: mean over episodes, and the finals' medians}."""
    out = {}
    for r in results["results"]:
        key = f"{r['backend']}/{r['task']}"
        values = {m: r[m]["mean"] for _, m in TABLE1_COLUMNS}
        values.update({f"median_{m}": r[m]["median"] for m in FINAL_LIMIT})
        # As eval prints it: the SDNN's synaptic operations per Lava step against the dense network's MACs.
        synops, macs = r.get("synops_per_lava_step"), r.get("dense_macs_per_inference")
        if synops and macs:
            values["synops_fraction"] = synops["median"] / macs["median"]
        out[key] = values
    return out


def _stress_values(stress: dict) -> dict:
    """(row, backend) -> success over both tasks and the random goals' median final errors."""
    out = {}
    for row in stress["rows"]:
        task = "random" if "random" in row["tasks"] else next(iter(row["tasks"]))
        out[f"{row['title']}/{row['backend']}"] = {
            "success_rate": row["all"]["success_rate"],
            **{f"median_{m}": row["tasks"][task][m]["median"] for m in FINAL_LIMIT},
        }
    return out


def _spread(values: list[dict]) -> dict:
    """key -> metric -> {mean, sd, min, max, n} over the seeds that have it."""
    out = {}
    for key in dict.fromkeys(k for v in values for k in v):
        metrics = dict.fromkeys(m for v in values if key in v for m in v[key])
        out[key] = {}
        for m in metrics:
            x = np.array([v[key][m] for v in values if key in v and m in v[key]], dtype=float)
            out[key][m] = {
                "mean": float(x.mean()),
                "sd": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
                "min": float(x.min()),
                "max": float(x.max()),
                "n": int(len(x)),
            }
    return out


def _misses(seed: str, values: dict) -> list[dict]:
    """The tasks where the seed's SDNN misses ``FINAL_LIMIT`` (median final) and its ANN meets it."""
    out = []
    for task in TASKS:
        ann, sdnn = values.get(f"{ANN}/{task}"), values.get(f"{SDNN}/{task}")
        if ann is None or sdnn is None:
            continue
        over = [m for m, limit in FINAL_LIMIT.items() if sdnn[f"median_{m}"] > limit]
        if over and all(ann[f"median_{m}"] <= FINAL_LIMIT[m] for m in over):
            out.append({"seed": seed, "task": task, "metrics": over, "sdnn": sdnn, "ann": ann})
    return out


# ------------------------------------------------------------------------------------------------ rendering
def markdown(result: dict) -> str:
    seeds, shipped = result["seeds"], result["per_seed"].get(SHIPPED)
    n = len(seeds)
    lines = [f"# Study over {n} training seeds ({', '.join(seeds)})", ""]
    if result["missing"]:
        lines += [f"Not finished, left out: {', '.join(result['missing'])}.", ""]
    lines += [
        "**Table I over training seeds: pose error (mean ± SD over the seeds of each seed's mean)**",
        "",
    ]
    head = ["Platform", "Task", *[name for name, _ in TABLE1_COLUMNS]]
    if shipped:
        head.append("shipped: Final Position [m]")
    lines += ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 2)]
    for task in TASKS:
        for backend in (ANN, SDNN):
            key = f"{backend}/{task}"
            stats = result["table1"].get(key)
            if stats is None:
                continue
            cells = [platform(backend), task]
            for _, m in TABLE1_COLUMNS:
                s = stats[m]
                scale = 100 if m == "success_rate" else 1
                cells.append(mean_sd(scale * s["mean"], scale * s["sd"]))
            if shipped:
                cells.append(fmt(shipped["eval"].get(key, {}).get("final_position_m_axis_mean")))
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *_per_seed_table(result), "", "![median final errors per seed](study_finals.png)", ""]
    lines += [*_stress_table(result), "", _note(result)]
    return "\n".join(lines) + "\n"


def _per_seed_table(result: dict) -> list[str]:
    head = ["seed"]
    for task in TASKS:
        head += [f"ANN {task}", f"SDNN {task}"]
    head += [
        "SDNN synops per Lava step / dense MACs",
        "within 0.1 cm, 0.1 deg",
        f"{DELAY_ROW}: SDNN / ANN success",
    ]
    lines = [
        "**Median final error on the held-out goals, per training seed (cm, deg)**",
        "",
        "| " + " | ".join(head) + " |",
        "|---|" + "---:|" * (len(head) - 1),
    ]
    missed = {(m["seed"], m["task"]) for m in result["misses"]}
    labels = [*result["seeds"], *([SHIPPED] if SHIPPED in result["per_seed"] else [])]
    for label in labels:
        values = result["per_seed"][label]["eval"]
        cells = [label if label != SHIPPED else "shipped (seed 1)"]
        ok = True
        for task in TASKS:
            for backend in (ANN, SDNN):
                v = values.get(f"{backend}/{task}")
                cells.append("–" if v is None else _final(v))
                if backend == SDNN and v is not None:
                    ok &= all(v[f"median_{m}"] <= lim for m, lim in FINAL_LIMIT.items())
        frac = values.get(f"{SDNN}/random", {}).get("synops_fraction")
        cells.append("–" if frac is None else f"{100 * frac:.1f} %")
        miss = [t for t in TASKS if (label, t) in missed]
        cells.append("yes" if ok else f"no ({', '.join(miss) or 'the ANN misses too'})")
        cells.append(_delay(result["per_seed"][label]["stress"]))
        lines.append("| " + " | ".join(cells) + " |")
    finals = [result["per_seed"][s]["eval"].get(f"{SDNN}/random") for s in result["seeds"]]
    finals = [f for f in finals if f]
    if len(finals) > 1:
        pos = np.array([100 * f["median_final_position_m"] for f in finals])
        deg = np.array([f["median_final_orientation_deg"] for f in finals])
        lines += [
            "",
            f"Spread of the SDNN's random-goal medians over the {len(finals)} seeds: "
            f"{pos.mean():.3f} ± {pos.std(ddof=1):.3f} cm (range {pos.min():.3f}-{pos.max():.3f}), "
            f"{deg.mean():.3f} ± {deg.std(ddof=1):.3f} deg (range {deg.min():.3f}-{deg.max():.3f}).",
        ]
    return lines


def _delay(stress: dict) -> str:
    """The SDNN's and the ANN's success in ``DELAY_ROW``, and whether it is within ``DELAY_MARGIN``."""
    sdnn, ann = (stress.get(f"{DELAY_ROW}/{b}", {}).get("success_rate") for b in (SDNN, ANN))
    if sdnn is None or ann is None:
        return "–"
    within = "within" if ann - sdnn <= DELAY_MARGIN + 1e-9 else "not within"
    return f"{100 * sdnn:.0f} % / {100 * ann:.0f} % ({within} {100 * DELAY_MARGIN:.0f} points)"


def _final(values: dict) -> str:
    cm, deg = 100 * values["median_final_position_m"], values["median_final_orientation_deg"]
    return ", ".join(f"{v:.3f}" if v >= 0.0005 else "< 0.001" for v in (cm, deg))


def _stress_table(result: dict) -> list[str]:
    shipped = result["per_seed"].get(SHIPPED)
    head = ["condition", "backend", "success (mean ± SD, min)", "median final, random (cm)", "(deg)"]
    if shipped:
        head += ["shipped: success"]
    lines = [
        "**Stress suite over training seeds (mean ± SD over the seeds)**",
        "",
        "| " + " | ".join(head) + " |",
        "|---|---|" + "---:|" * (len(head) - 2),
    ]
    for key, stats in result["stress"].items():
        title, backend = key.rsplit("/", 1)
        s, p, d = (
            stats["success_rate"],
            stats["median_final_position_m"],
            stats["median_final_orientation_deg"],
        )
        cells = [
            title,
            backend,
            f"{100 * s['mean']:.1f} ± {100 * s['sd']:.1f} % (min {100 * s['min']:.1f} %)",
            mean_sd(100 * p["mean"], 100 * p["sd"]),
            mean_sd(d["mean"], d["sd"]),
        ]
        if shipped:
            v = shipped["stress"].get(key)
            cells.append("–" if v is None else f"{100 * v['success_rate']:.1f} %")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _note(result: dict) -> str:
    any_seed = next(iter(result["per_seed"].values()), None)
    if any_seed is None:
        return "No seed has finished."
    ev, st = any_seed["eval_seeds"], any_seed["stress_seeds"]
    text = (
        f"Held-out goals: seeds {ev[0]}-{ev[-1]} of both tasks ({len(ev)} each); stress suite: seeds "
        f"{st[0]}-{st[-1]} ({len(st)} per task and row). Each seed was trained with the shipped training command, "
        "converted by `finetune` with its defaults (`export`'s `ASTROBEE` preset, then the DAgger stage), as the "
        "shipped SDNN is made, and flown by the ANN (torch) and by the SDNN in "
        "the bit-exact emulator of the Lava closed loop. Success: within 2 cm and 1 deg at the end."
    )
    if result["misses"]:
        text += " SDNN medians beyond 0.1 cm / 0.1 deg where the seed's ANN is within them: " + "; ".join(
            f"seed {m['seed']} {m['task']} ({', '.join(m['metrics'])})" for m in result["misses"]
        )
        text += "."
    return text


def figure(result: dict, path: Path) -> Path | None:
    """Each seed's median final error on the random goals, ANN and SDNN, against the 0.1 cm / 0.1 deg line."""
    labels = [*result["seeds"], *([SHIPPED] if SHIPPED in result["per_seed"] else [])]
    if not labels:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    x = np.arange(len(labels))
    for ax, (metric, unit, scale) in zip(
        axes, (("final_position_m", "cm", 100), ("final_orientation_deg", "deg", 1)), strict=True
    ):
        for offset, backend, name in ((-0.15, ANN, "ANN"), (0.15, SDNN, "SDNN")):
            y = [
                scale
                * result["per_seed"][s]["eval"].get(f"{backend}/random", {}).get(f"median_{metric}", np.nan)
                for s in labels
            ]
            ax.bar(x + offset, y, width=0.3, label=name)
        ax.axhline(scale * FINAL_LIMIT[metric], color="k", linestyle="--", linewidth=1)
        ax.set_xticks(x, [s if s != SHIPPED else "shipped" for s in labels])
        ax.set_xlabel("training seed")
        ax.set_ylabel(f"median final error [{unit}]")
        ax.set_yscale("log")
    axes[0].legend()
    fig.suptitle("Held-out random goals: median final error per training seed (dashed: 0.1 cm, 0.1 deg)")
    fig.tight_layout()
    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def write(result: dict, out: Path, json_too: bool = True) -> list[Path]:
    """``study.md``, ``study_finals.png`` and (``json_too``) ``study.json`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [atomic.write_text(out / "study.md", markdown(result))]
    fig = figure(result, out / "study_finals.png")
    if fig is not None:
        paths.append(fig)
    if json_too:
        paths.append(atomic.write_text(out / "study.json", json.dumps(result, indent=2)))
    return paths
