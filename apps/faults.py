"""``neuroflyer eval --faults``: the fault sweep (``neuroflyer.netx.faults``) flown by the ANN and the SDNN, with and
without each mitigation (``neuroflyer.netx.fault_controller``), on held-out random goals; ``faults.json`` holds
every row, ``faults.md`` and ``faults.png`` the table and the figure (``neuroflyer.apps.report.faults_report``).

Every row flies the same goals (seeds ``HELD_OUT + --seed-offset`` on) and, within a fault kind and rate, the same
fault schedules in every SDNN variant (drawn from ``(--fault-seed, goal seed)``). The SDNN flies the bit-exact
emulator on the chip's input path, which the Lava graph reproduces bit for bit under one schedule
(``neuroflyer.processes.sdnn_faults``); the ANN is the float32 actor.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from neuroflyer import atomic
from neuroflyer.netx.fault_controller import Mitigations

HELD_OUT = 100_000
"""First goal seed of the sweep (training and calibration never draw these)."""
SWEEP = {
    "weight": (1, 10, 100, 1000),
    "threshold": (10, 100),
    "state": (1, 10, 100, 1000),
    "drop": (0.01, 0.05, 0.2),
    "dead": (0.01, 0.05, 0.1),
    "stuck": (0.01, 0.05),
    "core": (4, 16, 64),
}
"""Rates per fault kind (units in ``neuroflyer.netx.faults``: flips per episode, message-loss probability,
neuron fraction, core size in neurons)."""
ALL = Mitigations(state_scrub_steps=10, weight_scrub_s=0.1, guard=True, compensate_dead=True)
VARIANTS = (
    ("ANN", None),
    ("SDNN", Mitigations()),
    ("SDNN + state scrub", Mitigations(state_scrub_steps=10)),
    ("SDNN + weight scrub", Mitigations(weight_scrub_s=0.1)),
    ("SDNN + guard", Mitigations(guard=True)),
    ("SDNN + compensation", Mitigations(compensate_dead=True)),
    ("SDNN + all", ALL),
)
"""The controllers of every row: the ANN, and the SDNN without and with each mitigation (state scrub every 1 s,
weight scrub every 0.1 s, the output guard, dead-neuron compensation) and all of them."""
TARGET = 0.99
"""The success a controller must keep."""


def fly_row(
    kind: str | None,
    rate: float,
    variant: str,
    mitigations,
    seeds: list[int],
    net,
    policy,
    fault_seed: int,
    episode_length: int | None = None,
):
    """One row: ``seeds`` random goals under ``kind`` at ``rate`` (None: nominal) for one controller
    (``episode_length`` control steps; None: the environment's 200)."""
    from neuroflyer.envs import fly
    from neuroflyer.envs.episode import eval_env_config
    from neuroflyer.models.shipped import DEFAULT_NET
    from neuroflyer.netx.faults import FaultSpec

    specs = [] if kind is None else [FaultSpec(kind, rate)]
    cfg = eval_env_config("random", episode_length=episode_length)
    if mitigations is None:
        from neuroflyer.netx.ann_faults import AnnFaultController, actor_layers

        controller = AnnFaultController(actor_layers(policy), seeds, specs, fault_seed, cfg.episode_length)
    else:
        from neuroflyer.netx.fault_controller import FaultController

        controller = FaultController(
            net or DEFAULT_NET, seeds, specs, fault_seed, mitigations, cfg.episode_length
        )
    start = time.perf_counter()
    episodes = fly(controller, cfg, seeds)
    wall = time.perf_counter() - start
    final = np.array([100 * e.final_position_m for e in episodes])
    row = {
        "kind": kind or "nominal",
        "rate": rate,
        "variant": variant,
        "mitigations": None if mitigations is None else asdict(mitigations),
        "success": float(np.mean([e.success for e in episodes])),
        "median_final_cm": float(np.median(final)),
        "worst_final_cm": float(final.max()),
        "median_final_deg": float(np.median([e.final_orientation_deg for e in episodes])),
        "host_s_per_episode": wall / len(seeds),
    }
    if mitigations is not None:
        counts = [e.counts for e in episodes]
        steps = cfg.episode_length
        for key in ("lava_steps", "synops", "state_scrubs", "weight_rewrites", "held_actions", "faults"):
            row[f"{key}_per_episode"] = float(np.mean([c[key] for c in counts]))
        row["synops_per_action"] = row["synops_per_episode"] / steps
        row["lava_steps_per_action"] = row["lava_steps_per_episode"] / steps
    return row


def sweep(
    kinds,
    seeds,
    net=None,
    policy=None,
    fault_seed: int = 0,
    progress=print,
    episode_length: int | None = None,
) -> dict:
    """Every (kind, rate) of ``SWEEP`` for ``kinds``, and the nominal flight, for every variant."""
    cases = [(None, 0.0)] + [(k, r) for k in kinds for r in SWEEP[k]]
    rows = []
    for kind, rate in cases:
        for variant, mitigations in VARIANTS:
            row = fly_row(
                kind, rate, variant, mitigations, list(seeds), net, policy, fault_seed, episode_length
            )
            rows.append(row)
            if progress is not None:
                progress(
                    f"{row['kind']:>9} {rate:<6g} {variant:<20} success {100 * row['success']:5.1f} %, "
                    f"median {row['median_final_cm']:.3f} cm, worst {row['worst_final_cm']:.2f} cm"
                )
    return {
        "bits": flip_bits(net),
        "episode_s": float(episode_length or 200) * 0.1,
        "seeds": list(seeds),
        "fault_seed": fault_seed,
        "kinds": list(kinds),
        "net": str(net) if net else None,
        "policy": str(policy) if policy else None,
        "target": TARGET,
        "rows": rows,
    }


def flip_bits(net=None) -> dict:
    """The SDNN's bits each bit-flip kind is drawn over (to turn flips per episode into flips per bit-hour)."""
    from neuroflyer.models.shipped import DEFAULT_NET
    from neuroflyer.netx.faults import BIT_FLIPS, flip_blocks
    from neuroflyer.netx.network import load_network

    network = load_network(net or DEFAULT_NET, first_layer=1)
    out = {}
    for kind in BIT_FLIPS:
        blocks, width = flip_blocks(network, kind)
        out[kind] = width * sum(b[1] for b in blocks)
    return out


def write(result: dict, out: Path) -> list[Path]:
    """``out/faults.json``, ``out/faults.md`` and ``out/faults.png``."""
    from neuroflyer.apps.report.faults_report import figure, markdown

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "faults.json", out / "faults.md", out / "faults.png"]
    atomic.write_text(paths[0], json.dumps(result, indent=2))
    atomic.write_text(paths[1], markdown(result, figure_name=paths[2].name))
    figure(result, paths[2])
    return paths


def parse_kinds(text: str) -> list[str]:
    """``--fault-kinds``: a comma-separated subset of ``SWEEP`` (``ValueError`` names the choices)."""
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in SWEEP]
    if bad or not kinds:
        raise ValueError(
            f"--fault-kinds: unknown {', '.join(bad) or 'nothing'}; choose from {', '.join(SWEEP)}"
        )
    return kinds


def run_from_args(args, seeds: list[int]) -> int:
    """``neuroflyer eval --faults``: the sweep written into ``--out`` (and its table and figure into ``--publish``)."""
    kinds = parse_kinds(args.fault_kinds)
    if args.report_only:  # redraw from the rows already flown (``neuroflyer.apps.evaluate`` checked the file)
        result = json.loads((Path(args.out) / "faults.json").read_text())
        result.setdefault("bits", flip_bits(result.get("net")))
        result.setdefault("episode_s", 20.0)
        paths = write(result, args.out)
        print(f"redrew {', '.join(map(str, paths[1:]))}", file=sys.stderr)
        return _publish(result, args.publish)
    result = sweep(
        kinds, seeds, args.net, args.policy, args.fault_seed, progress=lambda s: print(s, file=sys.stderr)
    )
    paths = write(result, args.out)
    print(paths[1].read_text())
    print(f"wrote {', '.join(map(str, paths))}", file=sys.stderr)
    return _publish(result, args.publish)


def _publish(result: dict, folder) -> int:
    """The table and the figure into ``folder`` (``--publish``; None: nowhere)."""
    if folder is not None:
        from neuroflyer.apps.report.faults_report import figure, markdown

        target = Path(folder)
        target.mkdir(parents=True, exist_ok=True)
        atomic.write_text(target / "faults.md", markdown(result, figure_name="faults.png"))
        figure(result, target / "faults.png")
        print(f"published {target / 'faults.md'} and {target / 'faults.png'}", file=sys.stderr)
    return 0


def run_checked(args, plan) -> int:
    """``eval --faults`` (``plan``: ``neuroflyer.apps.evaluate.EvalPlan``): every path checked and the kinds parsed
    before the sweep flies (``EvalError``, one line and exit 2, otherwise)."""
    from neuroflyer.apps.evaluate import EvalError
    from neuroflyer.folder_lock import check_free, lock_folder
    from neuroflyer.paths import JSON, PNG, TEXT, check_output

    if args.stress:
        raise EvalError("--faults and --stress are two reports; give one")
    try:
        parse_kinds(args.fault_kinds)
    except ValueError as exc:
        raise EvalError(str(exc)) from None
    check_free(args.out, "--out")
    if args.report_only:
        rows = Path(args.out) / "faults.json"
        if rows.is_symlink() or not rows.is_file():
            raise EvalError(f"--report-only: {rows} is not the rows of an earlier --faults run")
        try:  # drawing the table reads every field the report needs
            from neuroflyer.apps.report.faults_report import markdown

            markdown(json.loads(rows.read_text()))
        except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError) as exc:
            raise EvalError(
                f"--report-only: {rows} is not a --faults result ({type(exc).__name__})"
            ) from None
    inputs, allow = (("--policy", plan.policy), ("--net", plan.net)), plan.allow_package_data
    out = check_output(args.out, "--out", inputs=inputs, allow_package_data=allow, folder=True)
    for name, kind in (("faults.json", JSON), ("faults.md", TEXT), ("faults.png", PNG)):
        check_output(out / name, "--out", kind, inputs, allow)
    if args.publish is not None:
        folder = check_output(args.publish, "--publish", inputs=inputs, allow_package_data=allow, folder=True)
        for name, kind in (("faults.md", TEXT), ("faults.png", PNG)):
            check_output(folder / name, "--publish", kind, inputs, allow)
    out.mkdir(parents=True, exist_ok=True)
    lock_folder(out, "--out")
    seeds = [HELD_OUT + s for s in plan.seeds]
    return run_from_args(args, seeds)
