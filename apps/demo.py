"""``neuroflyer demo``: the paper's comparison in a few minutes, the shipped ANN against the shipped SDNN in Lava.

Flies ``torch`` (the PPO actor) and ``lava-cpu`` (the SDNN as a Lava process graph, ``Loihi2SimCfg``) over a few
seeds of both tasks, writes the full report (``neuroflyer eval``'s) and prints Tables I and II and its path.
Running it again replaces the demo's own earlier report; any other report in ``--out`` needs ``--overwrite``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from neuroflyer.apps import bounds

BACKENDS = ["torch", "lava-cpu"]
TASKS = ["undock", "random"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seeds", type=bounds.EPISODES, default=5, help="episodes per backend and task (default 5)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/demo"), help="report directory (default out/demo)"
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace a report there that the demo did not write"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from neuroflyer.paths import add_package_data_flag

    add_package_data_flag(parser)
    from neuroflyer.apps.lava_args import add_backend_arg, add_board_args, add_sdnn_model_arg

    add_backend_arg(parser, "the SDNN's backend (default lava-cpu)")
    add_sdnn_model_arg(parser)
    add_board_args(parser, power=True)
    from neuroflyer.apps.worker_args import add_worker_args

    add_worker_args(parser)


def run(args: argparse.Namespace) -> int:
    from neuroflyer.apps import evaluate
    from neuroflyer.apps.lava_args import board_from_args, lava_options
    from neuroflyer.apps.report import tables
    from neuroflyer.apps.report.store import read_manifest
    from neuroflyer.apps.worker_args import plan_from_args

    if args.seeds < 1:
        raise evaluate.EvalError(f"--seeds must be at least 1, not {args.seeds}")
    backends = ["torch", args.backend]
    workers = plan_from_args(args, backends)
    options = board_from_args(args, backends)
    previous = read_manifest(args.out) if args.out.is_dir() else None
    plan = evaluate.EvalPlan(
        backends=backends,
        tasks=list(TASKS),
        seeds=list(range(args.seeds)),
        out=args.out,
        overwrite=args.overwrite or (previous or {}).get("command") == "demo",
        progress=not args.no_progress,
        loihi2=options,
        command="demo",
        allow_package_data=args.allow_package_data,
        workers=workers,
        lava=lava_options(args, backends),
    )
    evaluate.check(plan)
    results = evaluate.execute(plan)
    print(tables.markdown(results, 1))
    print(tables.markdown(results, 2))
    print(f"report: {plan.out / 'report.md'} (figures in {plan.out / 'figures'})")
    return 0
