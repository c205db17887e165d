"""``neuroflyer eval``: fly every (backend, task) over the same seeds and write ``DIR/results.json``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from neuroflyer.apps.backends import BACKENDS, BATCHED_BACKENDS
from neuroflyer.envs.config import TASKS


def add_dynamics_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mass-scale", type=float, default=None, help="multiply the robot's mass (robustness)"
    )
    parser.add_argument("--inertia-scale", type=float, default=None, help="multiply its principal inertias")
    parser.add_argument(
        "--thrust-scale", type=float, default=None, help="multiply its force and torque limits"
    )


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backends", default="pd,torch", help=f"comma-separated, from {','.join(BACKENDS)}")
    parser.add_argument("--tasks", default="undock,random", help=f"comma-separated, from {','.join(TASKS)}")
    parser.add_argument("--seeds", type=int, default=10, help="episodes per (backend, task) (default 10)")
    parser.add_argument("--seed-offset", type=int, default=0, help="first episode seed (default 0)")
    parser.add_argument(
        "--policy", type=Path, default=None, help="torch checkpoint (default: the shipped one)"
    )
    parser.add_argument(
        "--net", type=Path, default=None, help="netx file for SDNN backends (default: shipped)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/eval"), help="output directory (default out/eval)"
    )
    add_dynamics_args(parser)


def evaluate(
    backends: list[str],
    tasks: list[str],
    seeds: list[int],
    policy: Path | None = None,
    net: Path | None = None,
    scales: dict | None = None,
    progress=print,
) -> list[dict]:
    """One record per (backend, task) with the metric statistics and the per-episode summaries."""
    from neuroflyer.apps.controllers import make_controller
    from neuroflyer.envs import eval_env_config, fly

    records = []
    for backend in backends:
        for task in tasks:
            env_cfg = eval_env_config(task, **(scales or {}))
            t0 = time.perf_counter()
            if backend in BATCHED_BACKENDS:
                path = policy if backend == "torch" else net
                controller = make_controller(backend, path, len(seeds), env_cfg)
                episodes = fly(controller, env_cfg, seeds)
            else:
                from neuroflyer.apps.closed_loop import fly_lava_episodes

                episodes = fly_lava_episodes(backend, net, env_cfg, seeds, progress=progress)
            stats = metric_stats(episodes)
            records.append(
                {
                    "backend": backend,
                    "task": task,
                    "num_episodes": len(episodes),
                    "seeds": [int(s) for s in seeds],
                    **stats,
                    "wall_s": time.perf_counter() - t0,
                    "episodes": [e.summary() for e in episodes],
                }
            )
            progress(
                f"{backend:>9} {task:>7}: final {100 * stats['final_position_m']['median']:.3f} cm "
                f"{stats['final_orientation_deg']['median']:.3f} deg (median), "
                f"success {100 * stats['success_rate']['mean']:.1f} %"
            )
    return records


def _split(value: str, allowed: tuple[str, ...], what: str) -> list[str]:
    items = [v.strip() for v in value.split(",") if v.strip()]
    bad = [v for v in items if v not in allowed]
    if bad or not items:
        raise SystemExit(
            f"neuroflyer eval: unknown {what} {bad or value!r}; choose from {', '.join(allowed)}"
        )
    return items


def run(args: argparse.Namespace) -> int:
    backends = _split(args.backends, BACKENDS, "backend")
    tasks = _split(args.tasks, TASKS, "task")
    if args.seeds < 1:
        raise SystemExit("neuroflyer eval: --seeds must be at least 1")
    seeds = list(range(args.seed_offset, args.seed_offset + args.seeds))
    scales = {
        "mass_scale": args.mass_scale,
        "inertia_scale": args.inertia_scale,
        "thrust_scale": args.thrust_scale,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    records = evaluate(backends, tasks, seeds, args.policy, args.net, scales)
    out = args.out / "results.json"
    out.write_text(json.dumps({"scales": scales, "results": records}, indent=2))
    print(f"wrote {out}", file=sys.stderr)
    return 0


def metric_stats(episodes) -> dict:
    """Mean, standard deviation and median of each pose metric over episodes, plus the success rate."""
    import numpy as np

    from neuroflyer.envs.episode import SCALAR_METRICS

    out = {}
    for key in SCALAR_METRICS:
        values = np.array([getattr(e, key) for e in episodes])
        out[key] = {
            "mean": float(values.mean()),
            "sd": float(values.std()),
            "median": float(np.median(values)),
        }
    success = np.array([e.success for e in episodes], dtype=float)
    out["success_rate"] = {"mean": float(success.mean()), "sd": float(success.std())}
    return out
