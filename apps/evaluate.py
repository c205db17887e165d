"""``neuroflyer eval``: fly every (backend, task) over the same seeds and write the paper's results section.

``DIR`` receives ``results.json`` (every metric as mean, SD and median per backend and task),
``trajectories.npz``, Tables I and II (Markdown and CSV, the paper's rows beside ours), the figures and
``report.md`` (``neuroflyer.apps.report``). Episodes are appended to ``DIR/episodes.jsonl`` as they finish, so a
run stopped by Ctrl-C, SIGTERM, a diverged simulation or a failed Lava run still writes the report of what
finished, and ``--resume`` flies only the rest. Every input and output path is checked before anything flies.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

from neuroflyer.apps import bounds
from neuroflyer.envs.config import TASKS
from neuroflyer.envs.seeds import HELD_OUT_SEED0
from neuroflyer.errors import NeuroflyerError
from neuroflyer.netx.run_config import LavaOptions
from neuroflyer.processes.backends import BACKENDS, LAVA_BACKENDS, SDNN_BACKENDS
from neuroflyer.workers import WorkerPlan

DEFAULT_BACKENDS = "torch,emulator,lava-cpu"
ASTROBEE_SEED0 = 0
"""``--seed-offset``'s default for the Astrobee tasks (their goals of seeds 0.. are no training's)."""
GYM_SEED0 = HELD_OUT_SEED0
"""``--seed-offset``'s default with ``--env``: ``train --env`` resets its N environments with seeds
``seed..seed+N-1`` (small numbers), so a Gymnasium evaluation starts at the held-out seeds."""


class EvalError(NeuroflyerError, ValueError):
    """A bad argument of ``eval`` or ``demo``; found before anything flies."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--backends",
        default=DEFAULT_BACKENDS,
        help=f"comma-separated, from {','.join(BACKENDS)} (default {DEFAULT_BACKENDS})",
    )
    parser.add_argument("--tasks", default="undock,random", help=f"comma-separated, from {','.join(TASKS)}")
    parser.add_argument(
        "--seeds", type=bounds.EPISODES, default=10, help="episodes per (backend, task) (default 10)"
    )
    parser.add_argument(
        "--seed-offset",
        type=bounds.FIRST_SEED,
        default=None,
        help=f"first episode seed (default {ASTROBEE_SEED0}; with --env, {GYM_SEED0})",
    )
    parser.add_argument(
        "--policy", type=Path, default=None, help="torch checkpoint (default: the shipped one)"
    )
    parser.add_argument(
        "--net", type=Path, default=None, help="netx file for SDNN backends (default: shipped)"
    )
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="torch device of the ANN")
    parser.add_argument(
        "--out", type=Path, default=Path("out/eval"), help="report directory (default out/eval)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace a report already in --out")
    parser.add_argument("--resume", action="store_true", help="fly only the episodes --out does not hold yet")
    parser.add_argument(
        "--report-only", action="store_true", help="redraw the report in --out from its episodes; fly nothing"
    )
    parser.add_argument(
        "--publish", type=Path, default=None, help="also copy tables, figures, results to DIR"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from neuroflyer.paths import add_package_data_flag

    add_package_data_flag(parser)
    parser.add_argument(
        "--no-figures", action="store_true", help="tables, results.json and trajectories only"
    )
    from neuroflyer.apps.condition_flags import add_condition_args, add_steps_per_control_arg

    add_condition_args(parser)
    add_steps_per_control_arg(parser)
    parser.add_argument(
        "--stress",
        action="store_true",
        help="fly the stress suite instead (neuroflyer.envs.stress): --out/stress.json, stress.md",
    )
    parser.add_argument(
        "--faults",
        action="store_true",
        help="fly the hardware-fault sweep instead (neuroflyer.apps.faults; goals 100000 + --seed-offset on): "
        "--out/faults.json, faults.md, faults.png",
    )
    parser.add_argument(
        "--fault-kinds",
        default="weight,threshold,state,drop,dead,stuck,core",
        help="--faults: the fault kinds to sweep, comma-separated (default all)",
    )
    parser.add_argument(
        "--fault-seed",
        type=bounds.FIRST_SEED,
        default=0,
        help="--faults: seed of the fault schedules (default 0)",
    )
    from neuroflyer.apps.lava_args import add_board_args, add_run_args, add_sdnn_model_arg

    add_run_args(parser)
    add_sdnn_model_arg(parser)
    add_board_args(parser, power=True)
    from neuroflyer.apps.worker_args import add_worker_args

    add_worker_args(parser)
    from neuroflyer.apps.eval_gym import add_args

    add_args(parser)  # --env NAME --actor FILE: a Gymnasium task instead (neuroflyer.apps.eval_gym)


@dataclass
class EvalPlan:
    """A checked evaluation: everything ``execute`` needs, every path already proven usable."""

    backends: list[str]
    tasks: list[str]
    seeds: list[int]
    out: Path
    scales: dict = field(default_factory=dict)
    policy: Path | None = None
    net: Path | None = None
    device: str = "cpu"
    overwrite: bool = False
    resume: bool = False
    report_only: bool = False
    publish: Path | None = None
    progress: bool = True
    figures: bool = True
    loihi2: object = None
    command: str = "eval"
    steps_per_control: int | None = None
    allow_package_data: bool = False
    lava: LavaOptions = field(default_factory=LavaOptions)
    """The Lava run options (``--input-path``, ``--sdnn-model``, ``--stall-timeout``), checked for every Lava
    backend of the run; each flies them ``on`` itself, the emulator takes the input path."""
    workers: WorkerPlan = field(default_factory=WorkerPlan)

    def config(self) -> dict:
        return {
            "command": self.command,
            "backends": self.backends,
            "tasks": self.tasks,
            "seeds": self.seeds,
            "scales": self.scales,
            "policy": str(self.policy) if self.policy else None,
            "net": str(self.net) if self.net else None,
            "device": self.device,
            "steps_per_control": self.steps_per_control,
            "input_path": self.lava.input_path,
            "sdnn_model": self.lava.sdnn_model,
            "loihi2": self.loihi2.as_dict() if "loihi2" in self.backends else None,
            "files": self.files(),
        }

    def files(self) -> dict:
        """The files flown, each with its sha256: the netx file (SDNN backends) and the checkpoint (torch)."""
        from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY, display_path
        from neuroflyer.paths import file_sha256

        out = {}
        for key, path, used in (
            ("net", self.net or DEFAULT_NET, any(b in SDNN_BACKENDS for b in self.backends)),
            ("policy", self.policy or DEFAULT_POLICY, "torch" in self.backends),
        ):
            if used and Path(path).is_file():
                out[key] = {"path": display_path(path), "sha256": file_sha256(path)}
        return out


def split(value: str, allowed: tuple[str, ...], what: str) -> list[str]:
    items = [v.strip() for v in value.split(",") if v.strip()]
    bad = [v for v in items if v not in allowed]
    if bad or not items:
        raise EvalError(f"unknown {what} {', '.join(bad) or repr(value)}; choose from {', '.join(allowed)}")
    return list(dict.fromkeys(items))


def plan_from_args(args: argparse.Namespace) -> EvalPlan:
    from neuroflyer.apps.condition_flags import check_steps_per_control, conditions_from_args
    from neuroflyer.apps.lava_args import board_from_args, lava_options
    from neuroflyer.apps.worker_args import plan_from_args as workers_from_args

    if args.seeds < 1:
        raise EvalError(f"--seeds must be at least 1, not {args.seeds}")
    first = ASTROBEE_SEED0 if args.seed_offset is None else args.seed_offset
    if first < 0:
        raise EvalError(f"--seed-offset must be 0 or more, not {first}")
    if args.loihi_power_steps < 0 or (args.loihi_chips is not None and args.loihi_chips < 1):
        raise EvalError("--loihi-power-steps must be 0 or more and --loihi-chips at least 1")
    backends = split(args.backends, BACKENDS, "backend")
    workers = workers_from_args(args, [] if args.report_only else backends)
    loihi2 = board_from_args(args, [] if args.report_only else backends)
    conditions = conditions_from_args(args)
    k = check_steps_per_control(args.steps_per_control, backends, args.net, conditions)
    return EvalPlan(
        backends=backends,
        steps_per_control=k,
        tasks=split(args.tasks, TASKS, "task"),
        seeds=list(range(first, first + args.seeds)),
        out=args.out,
        scales=conditions,
        policy=args.policy,
        net=args.net,
        device=args.device,
        overwrite=args.overwrite,
        resume=args.resume,
        report_only=args.report_only,
        publish=args.publish,
        progress=not args.no_progress,
        figures=not args.no_figures,
        allow_package_data=args.allow_package_data,
        loihi2=loihi2,
        lava=lava_options(args, backends),
        workers=workers,
    )


def check(plan: EvalPlan) -> None:
    """Refuse, before anything flies, what cannot run: backends, device, input files, output directories."""
    from neuroflyer.apps.report.store import check_output_dir
    from neuroflyer.folder_lock import check_free

    if plan.overwrite and plan.resume:
        raise EvalError("--overwrite and --resume contradict each other; pick one")
    check_free(plan.out, "output directory")  # a second writer is refused at once, before the slow checks
    if not plan.report_only:
        from neuroflyer.netx.run_config import require_backend

        for backend in plan.backends:
            if backend in LAVA_BACKENDS:
                require_backend(backend)
        if plan.device == "cuda":
            import torch

            if not torch.cuda.is_available():
                raise EvalError("--device cuda: torch sees no CUDA GPU here; use --device cpu")
        if "torch" in plan.backends:
            from neuroflyer.models.actor import load_policy
            from neuroflyer.models.shipped import DEFAULT_POLICY

            load_policy(plan.policy or DEFAULT_POLICY)
        if any(b in SDNN_BACKENDS for b in plan.backends):
            from neuroflyer.processes.closed_loop import load_checked

            load_checked(plan.net)
    # Locked from here to the end of the command: nothing below is read, flown or removed by two runs at once.
    inputs = (("--policy", plan.policy), ("--net", plan.net))
    allow = plan.allow_package_data
    resume = plan.resume or plan.report_only
    plan.out = check_output_dir(plan.out, plan.overwrite, resume, inputs, allow)
    if plan.report_only and not (plan.out / "episodes.jsonl").is_file():
        raise EvalError(f"--report-only: {plan.out} holds no episodes.jsonl to report from")
    if plan.publish is not None:
        plan.publish = check_output_dir(plan.publish, True, False, inputs, allow)
    if plan.resume:
        _check_resumable(plan)


def _check_resumable(plan: EvalPlan) -> None:
    from neuroflyer.apps.report.store import read_manifest

    old = read_manifest(plan.out)
    if old is None:
        return
    new = plan.config()
    differ = [
        k
        for k in ("scales", "policy", "net", "device", "steps_per_control", "input_path")
        if old.get(k, "netx" if k == "input_path" else None) != new.get(k)
    ]
    if differ:
        raise EvalError(f"--resume: {plan.out} was flown with other {', '.join(differ)}; use another --out")


def execute(plan: EvalPlan) -> list[dict]:
    """Fly what is missing, write the report (also after a stop, from what finished), return the results."""
    from neuroflyer.apps.report.eval_report import publish, write_report
    from neuroflyer.apps.report.flights import FlightJob, FlightOptions, fly_jobs
    from neuroflyer.apps.report.store import EpisodeLog, clear_report, episode_key, write_manifest
    from neuroflyer.atomic import OutputWriteError
    from neuroflyer.envs import eval_env_config

    if plan.overwrite:
        clear_report(plan.out)
    log = EpisodeLog(plan.out)
    if plan.resume:
        dropped = log.repair()  # appends must start on a fresh line, after whole records only
        if dropped:
            print(f"--resume: {dropped}", file=sys.stderr)
    config = plan.config()
    if not plan.report_only:
        if "loihi2" in plan.backends:
            from neuroflyer.netx.loihi2 import apply_host

            apply_host(plan.loihi2)
        write_manifest(plan.out, config)
        done = {episode_key(r) for r in log.read() if r["complete"]}
        jobs = [
            FlightJob(b, t, eval_env_config(t, **plan.scales), plan.seeds)
            for b in plan.backends
            for t in plan.tasks
        ]
        options = FlightOptions(
            policy=plan.policy,
            net=plan.net,
            device=plan.device,
            loihi2=plan.loihi2,
            steps_per_control=plan.steps_per_control,
            lava=plan.lava,
        )
        try:
            fly_jobs(jobs, options, log, done, progress=plan.progress, plan=plan.workers)
        except BaseException:
            records = log.read()
            if records:
                try:
                    write_report(plan.out, records, config, figures_on=plan.figures)
                except OutputWriteError:
                    pass  # a full disk: the error that stopped the run says so, and --resume writes the report
                else:
                    n = sum(r["complete"] for r in records)
                    print(f"wrote the report of the {n} finished episode(s) to {plan.out}", file=sys.stderr)
            raise
    report = write_report(plan.out, log.read(), config, figures_on=plan.figures)
    if plan.publish is not None:
        publish(plan.out, plan.publish)
    return report["results"]


def print_summary(results: list[dict], out: Path) -> None:
    for r in results:
        fp, fo, sr = r["final_position_m"], r["final_orientation_deg"], r["success_rate"]
        if fp is None:
            continue
        synops, macs = r.get("synops_per_lava_step"), r.get("dense_macs_per_inference")
        activity = ""
        if (
            synops and macs
        ):  # the dense network does its MACs once per action; the SDNN's ops are per Lava step
            activity = f", {100 * synops['median'] / macs['median']:.1f} % of the dense MACs per Lava step"
        print(
            f"{r['backend']:>9} {r['task']:>7}: final {100 * fp['median']:.3f} cm {fo['median']:.3f} deg (median), "
            f"success {100 * sr['mean']:.1f} % of {r['num_episodes']}{activity}"
        )
    print(f"report: {out / 'report.md'}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    if args.env is not None:
        from neuroflyer.apps import eval_gym

        return eval_gym.run(args)
    plan = plan_from_args(args)
    if args.faults:
        from neuroflyer.apps.faults import run_checked

        return run_checked(args, plan)
    if args.stress:
        from neuroflyer.apps.stress import run_from_args
        from neuroflyer.folder_lock import check_free, lock_folder
        from neuroflyer.paths import JSON, TEXT, check_output

        check_free(args.out, "--out")
        inputs, allow = (("--policy", plan.policy), ("--net", plan.net)), plan.allow_package_data
        out = check_output(args.out, "--out", inputs=inputs, allow_package_data=allow, folder=True)
        for name, kind in (("stress.json", JSON), ("stress.md", TEXT)):
            check_output(out / name, "--out", kind, inputs, allow)
        if args.publish is not None:  # the table alone: the episodes stay in --out
            folder = check_output(
                args.publish, "--publish", inputs=inputs, allow_package_data=allow, folder=True
            )
            check_output(folder / "stress.md", "--publish", TEXT, inputs, allow)
        out.mkdir(parents=True, exist_ok=True)
        lock_folder(out, "--out")
        return run_from_args(args, plan.backends, plan.seeds, plan.tasks, plan.workers, plan.lava)
    check(plan)
    results = execute(plan)
    print_summary(results, plan.out)
    return 0
