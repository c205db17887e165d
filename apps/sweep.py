"""``neuroflyer sweep``: the precision/operations frontier, one point per hidden threshold (converted, and with
``--finetune`` also fine-tuned), flown closed loop by the bit-exact emulator; writes ``DIR/frontier.json`` and
``DIR/frontier.png`` (final error against synaptic operations), with the baselines beside them.

Each point (the plain baseline one of them) is a unit of ``neuroflyer.workers``: converted, fine-tuned and
flown on ``--workers`` processes or Ray tasks, its .net written by the unit, the frontier in the serial order.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neuroflyer.apps import bounds
from neuroflyer.netx.errors import NetxError

if TYPE_CHECKING:
    import numpy as np

PAPER_SDNN = {"label": "paper's Loihi 2 SDNN", "median_final_cm": 40.2, "median_final_deg": 9.1}
"""Stewart et al.'s SDNN on Loihi 2 (random goals); no operation count is published."""


def _points(text: str) -> list[float | tuple[float, float]]:
    """``0,0.1`` (one threshold for both hidden layers) or ``0:0.015625`` (one per hidden layer) per point."""
    try:
        values = [
            tuple(float(t) for t in v.split(":")) if ":" in v else float(v)
            for v in text.split(",")
            if v.strip()
        ]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers or T1:T2 pairs, got {text!r}"
        ) from exc
    if not values:
        raise argparse.ArgumentTypeError("expected at least one threshold")
    if any(isinstance(v, tuple) and len(v) != 2 for v in values):
        raise argparse.ArgumentTypeError(
            f"a T1:T2 point needs one threshold per hidden layer (2), got {text!r}"
        )
    flat = [t for v in values for t in (v if isinstance(v, tuple) else (v,))]
    if any(bounds.THRESHOLD.parse(t) is None for t in flat):
        raise argparse.ArgumentTypeError(
            f"each threshold must be {bounds.THRESHOLD.describe()}, got {text!r}"
        )
    seen: dict[tuple[float, float] | str, float | tuple[float, float]] = {}
    for v in values:
        # T is T:T for both hidden layers; two points may also not share a file name (``_name``'s 6 digits).
        for key in (v if isinstance(v, tuple) else (v, v), _name(v)):
            if key in seen:
                raise argparse.ArgumentTypeError(
                    f"points {_name(seen[key])} and {_name(v)} are the same point (or name the same file); "
                    "give each threshold once"
                )
            seen[key] = v
    return values


def _name(t: float | tuple[float, float] | list[float]) -> str:
    """A point's threshold as written on the command line (a per-layer pair reads back from JSON as a list)."""
    return ":".join(f"{v:g}" for v in t) if isinstance(t, tuple | list) else f"{t:g}"


def configure(parser: argparse.ArgumentParser) -> None:
    from neuroflyer.apps import export
    from neuroflyer.apps.finetune import add_finetune_args
    from neuroflyer.apps.worker_args import add_worker_args

    export.configure(parser)  # --policy, --out (here a directory) and the conversion options and levers
    parser.add_argument(
        "--thresholds",
        type=_points,
        default=[0, 0.025, 0.05, 0.1, 0.2, 0.4],
        help="hidden thresholds, one point each, T for both hidden layers or T1:T2 for each "
        "(default 0,0.025,0.05,0.1,0.2,0.4)",
    )
    parser.add_argument("--finetune", action="store_true", help="also fine-tune each point")
    parser.add_argument(
        "--seeds", type=bounds.EPISODES, default=200, help="random goals per point (default 200)"
    )
    parser.add_argument(
        "--seed-offset",
        type=bounds.FIRST_SEED,
        default=100000,
        help="first random-goal seed (default 100000, held out)",
    )
    parser.add_argument(
        "--no-baseline", action="store_true", help="skip the plain-conversion baseline at threshold 0.1"
    )
    add_finetune_args(parser)
    add_worker_args(parser)


@dataclass(frozen=True)
class SweepInputs:
    """What every point of one sweep shares."""

    policy: Any
    """The loaded policy (``models.actor.load_policy``): its float actor, path and sha256."""
    obs: np.ndarray
    """Calibration observations, one row per observation (12 columns)."""
    seeds: list[int]
    """The random-goal seeds each point flies."""
    sigma_delta: str
    """The SigmaDelta model each point is converted for and flown with."""
    reference: dict
    """The float actor's episodes per task on the same seeds (``frontier.ann_episodes``): the RMSE reference."""


@dataclass(frozen=True)
class SweepPoint:
    """One unit of the sweep: ``config``'s conversion (fine-tuned with ``finetune`` where given) written to
    ``path``, then flown closed loop by the emulator."""

    label: str
    """The point's name in the frontier and the log."""
    path: Path
    """Where the point's .net goes (inside ``--out``)."""
    threshold: float | list[float]
    """The hidden threshold as written to frontier.json (a per-layer pair as a list)."""
    config: Any
    """The conversion recipe (``netx.recipe``), checked."""
    finetune: Any | None
    """The ``FinetuneConfig``, or None for the converted file alone."""
    inputs: SweepInputs

    def __str__(self) -> str:
        return self.label


def fly_point(unit: SweepPoint) -> tuple[dict, float]:
    """The point's frontier entry and the seconds it took; its file is complete under ``unit.path`` after.

    One torch thread, here as on a worker: torch may round the conversion's calibration pass by its thread count,
    and a point's file and figures must not depend on ``--workers``."""
    from neuroflyer.apps.finetune import convert_and_finetune
    from neuroflyer.atomic import atomic_path
    from neuroflyer.models.threads import torch_threads
    from neuroflyer.netx.convert import convert_actor
    from neuroflyer.netx.frontier import evaluate_file
    from neuroflyer.netx.network import SIGMA_DELTA, load_network

    t0 = time.perf_counter()
    inputs, policy = unit.inputs, unit.inputs.policy
    with torch_threads(1):
        if unit.finetune is None:
            with atomic_path(
                unit.path
            ) as tmp:  # a stopped sweep leaves no half-converted file under its name
                convert_actor(policy.actor, inputs.obs, tmp, unit.config, policy.sha256, str(policy.path))
        else:
            convert_and_finetune(
                policy, inputs.obs, unit.config, unit.finetune, unit.path, progress=lambda s: None
            )
        point = {
            "label": unit.label,
            "file": str(unit.path),
            "threshold": unit.threshold,
            "finetuned": unit.finetune is not None,
        }
        # From the file: fine-tuning with --threshold-lr may have moved them.
        point["vth_mant"] = [
            layer.vth_mant for layer in load_network(unit.path).layers if layer.neuron == SIGMA_DELTA
        ]
        point.update(evaluate_file(unit.path, inputs.seeds, inputs.sigma_delta, inputs.reference))
    return point, time.perf_counter() - t0


def run(args: argparse.Namespace) -> int:
    from neuroflyer.apps import export
    from neuroflyer.apps.finetune import finetune_config, model_of
    from neuroflyer.apps.worker_args import plan_from_args
    from neuroflyer.atomic import atomic_path, write_text
    from neuroflyer.folder_lock import check_free, lock_folder
    from neuroflyer.models.actor import load_policy
    from neuroflyer.netx.frontier import ann_episodes, pose_metrics
    from neuroflyer.netx.recipe import without_levers
    from neuroflyer.paths import check_output
    from neuroflyer.workers import run_units

    if args.seeds < 1:
        raise NetxError(f"--seeds must be at least 1, got {args.seeds}")
    workers = plan_from_args(args)
    check_free(args.out, "--out")
    inputs = export.input_files(args)
    out_dir = check_output(
        args.out, "--out", inputs=inputs, allow_package_data=args.allow_package_data, folder=True
    )
    args.out = out_dir / "check.net"  # export's checks want a file path; each point writes its own
    base = export.check_arguments(args)
    for name, kind in _outputs(args):
        check_output(out_dir / name, "--out", kind, inputs, args.allow_package_data)
    model = model_of(args)
    base = dataclasses.replace(base, sigma_delta=model)
    ft_cfg = finetune_config(args, model) if args.finetune else None
    planned = []  # (label, file name, threshold, config, fine-tuning): every one checked before the folder
    if not args.no_baseline:
        plain = without_levers(base).replace(threshold=0.1, layer_thresholds=None)
        planned.append(("plain conversion 0.1", "plain_t0.1.net", 0.1, plain, None))
    for t in args.thresholds:
        layers = t if isinstance(t, tuple) else None
        config = dataclasses.replace(base, threshold=layers[0] if layers else t, layer_thresholds=layers)
        config.check()
        threshold = list(t) if layers else t
        planned.append((f"levers {_name(t)}", f"sdnn_t{_name(t)}.net", threshold, config, None))
        if ft_cfg is not None:
            label = f"levers + finetune {_name(t)}"
            planned.append((label, f"sdnn_t{_name(t)}_finetuned.net", threshold, config, ft_cfg))
    policy = load_policy(args.policy)
    obs = export.calibration_observations(policy.actor, args, base)
    # Every refusal is behind us: a refused sweep leaves no folder (nor a lock file) behind.
    out_dir.mkdir(parents=True, exist_ok=True)
    lock_folder(out_dir, "--out")  # one sweep per folder, until this command ends
    seeds = list(range(args.seed_offset, args.seed_offset + args.seeds))
    reference = ann_episodes(policy.actor, seeds)
    ann = {task: pose_metrics(eps) for task, eps in reference.items()}
    shared = SweepInputs(policy, obs, seeds, model, reference)
    units = [SweepPoint(label, out_dir / name, t, c, ft, shared) for label, name, t, c, ft in planned]
    points = []

    def add(index: int, result: tuple[dict, float]) -> None:
        point, seconds = result
        points.append(point)
        r, u = point["random"], point["undock"]
        print(
            f"{point['label']:>22}: random {r['median_final_cm']:.3f} cm {r['median_final_deg']:.3f} deg "
            f"ok {100 * r['success_rate']:.1f} %, undock {u['median_final_cm']:.3f} cm "
            f"{u['median_final_deg']:.3f} deg, synops {100 * point['synops_fraction']:.1f} %, "
            f"violations {point['limit_violations']}, vThMant {point['vth_mant']} ({seconds:.0f} s)",
            flush=True,
        )

    run_units(fly_point, units, workers, on_result=add)
    result = {
        "policy": str(policy.path),
        "policy_sha256": policy.sha256,
        "sigma_delta_model": model,
        "seeds": [seeds[0], seeds[-1]],
        "ann": ann,
        "paper_sdnn": PAPER_SDNN,
        "points": points,
    }
    write_text(out_dir / "frontier.json", json.dumps(result, indent=2))
    with atomic_path(out_dir / "frontier.png") as tmp:
        plot_frontier(result, tmp)
    print(f"wrote {out_dir / 'frontier.json'} and {out_dir / 'frontier.png'}")
    return 0


def _outputs(args: argparse.Namespace) -> list[tuple[str, str]]:
    """Every file the sweep writes into ``--out``, with its kind."""
    from neuroflyer.paths import HDF5, JSON, PNG

    names = [] if args.no_baseline else ["plain_t0.1.net"]
    for t in args.thresholds:
        names += [f"sdnn_t{_name(t)}.net", *([f"sdnn_t{_name(t)}_finetuned.net"] if args.finetune else [])]
    return [*((n, HDF5) for n in names), ("frontier.json", JSON), ("frontier.png", PNG)]


def plot_frontier(result: dict, path: Path) -> None:
    """Median final error (position and orientation) against synaptic operations, one marker per point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, key, unit in ((axes[0], "median_final_cm", "cm"), (axes[1], "median_final_deg", "deg")):
        for finetuned, marker, name in ((False, "o", "converted (levers)"), (True, "s", "fine-tuned")):
            pts = [
                p
                for p in result["points"]
                if p["finetuned"] == finetuned and not p["label"].startswith("plain")
            ]
            if pts:
                ax.plot(
                    [100 * p["synops_fraction"] for p in pts],
                    [p["random"][key] for p in pts],
                    marker,
                    ls="-",
                    label=name,
                )
                for p in pts:
                    ax.annotate(
                        _name(p["threshold"]),
                        (100 * p["synops_fraction"], p["random"][key]),
                        fontsize=7,
                    )
        for p in result["points"]:
            if p["label"].startswith("plain"):
                ax.plot(100 * p["synops_fraction"], p["random"][key], "x", ms=9, label="plain conversion 0.1")
        ax.axhline(result["ann"]["random"][key], color="k", lw=0.8, ls=":", label="ANN")
        ax.axhline(result["paper_sdnn"][key], color="r", lw=0.8, ls="--", label="paper's SDNN")
        ax.set_xlabel("synaptic ops per Lava step, % of the dense MACs")
        ax.set_ylabel(f"median final error, {unit} (random goals)")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{result['sigma_delta_model']} SigmaDelta, seeds {result['seeds'][0]}-{result['seeds'][1]}")
    fig.savefig(path, dpi=120)
    plt.close(fig)
