"""The damaged-input matrix: generated damaged netx files and checkpoints (``damage``) through every command that
reads them, each run in its own process with a time bound; prints one JSON line per run and a summary.

    ./nf python tests/damage_matrix.py --netx 160 --checkpoints 60 --out /tmp/damage.jsonl
    ./nf python tests/damage_matrix.py --netx 0 --checkpoints 0 --hostile    # issue 28's hostile files alone

A run is handled when it exits 0 (the file is still valid) or 2 with one error line, with no traceback, within
``--timeout`` seconds. A hostile file (``--hostile``: checkpoints whose pickle writes a marker file, netx files
that read other files) is handled only when refused (exit 2, one line) and the marker was never written.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from damage import (  # noqa: E402
    checkpoint_cases,
    hostile_checkpoint_cases,
    hostile_netx_cases,
    netx_cases,
    outcome_ok,
    sample,
    v2_copy,
)
from lava_probe import neuroflyer_command  # noqa: E402


def run_command(argv: list[str], timeout_s: float = 60.0) -> tuple[int | None, str, float]:
    """``neuroflyer ARGV`` in its own process: (exit status or None when it ran past ``timeout_s``, output,
    seconds)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [*neuroflyer_command(), *argv], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        output, _ = proc.communicate(timeout=timeout_s)
        rc = proc.returncode
    except subprocess.TimeoutExpired:
        proc.kill()
        output, _ = proc.communicate()
        rc = None
    return rc, output, time.perf_counter() - t0


def run_forked(argv: list[str], timeout_s: float = 60.0) -> tuple[int | None, str, float]:
    """``neuroflyer ARGV`` as ``run_command`` does, in a process forked from this one (whose imports it
    shares, so a refusal costs no interpreter start-up): ``main``'s exit status, or 1 and the traceback of an
    exception it let out."""
    import os
    import signal
    import traceback

    t0 = time.perf_counter()
    with tempfile.NamedTemporaryFile("w+", suffix=".log") as log:
        pid = os.fork()
        if pid == 0:  # the child: the command line's own process, as far as main can tell
            os.setpgid(0, 0)
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            code = 1
            try:
                from neuroflyer.apps.cli import main

                code = main(argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
            except BaseException:
                traceback.print_exc()
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code if isinstance(code, int) else 1)
        rc = None
        while time.perf_counter() - t0 < timeout_s:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                rc = os.waitstatus_to_exitcode(status)
                break
            time.sleep(0.05)
        if rc is None:
            os.killpg(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        log.seek(0)
        return rc, log.read(), time.perf_counter() - t0


def preload() -> None:
    """Import what the commands import, once, before forking them."""
    import importlib

    for module in (
        "numpy",
        "h5py",
        "torch",
        "mujoco",
        "neuroflyer.apps.cli",
        "neuroflyer.apps.fly",
        "neuroflyer.apps.verify",
        "neuroflyer.apps.evaluate",
        "neuroflyer.apps.export",
        "neuroflyer.apps.train",
        "neuroflyer.netx.validate",
        "neuroflyer.netx.emulator",
        "neuroflyer.netx.lava_run",
        "neuroflyer.models.actor",
        "neuroflyer.train.runner",
    ):
        importlib.import_module(module)


NETX_COMMANDS = {
    "fly emulator": (["fly", "--backend", "emulator", "--policy", "{f}"], 1.0),
    "verify": (["verify", "{f}", "--steps", "50"], 1.0),
    "fly lava-cpu": (["fly", "--backend", "lava-cpu", "--policy", "{f}"], 0.35),
    "eval": (
        [
            "eval",
            "--backends",
            "emulator",
            "--tasks",
            "undock",
            "--seeds",
            "1",
            "--net",
            "{f}",
            "--out",
            "{d}/eval",
            "--no-figures",
            "--no-progress",
        ],
        0.12,
    ),
}
"""Command, and the fraction of the netx files it is run on (spread over the kinds of damage)."""

CHECKPOINT_COMMANDS = {
    "fly torch": (["fly", "--backend", "torch", "--policy", "{f}"], 1.0),
    "export": (["export", "--policy", "{f}", "--out", "{d}/out.net", "--calibration-seeds", "2"], 1.0),
    "train --resume": (
        ["train", "--resume", "{f}", "--num-envs", "16", "--iterations", "1", "--out", "{d}/run"],
        1.0,
    ),
}


HOSTILE_CHECKPOINT_COMMANDS = {
    **{label: argv for label, (argv, _) in CHECKPOINT_COMMANDS.items()},
    "eval torch": [
        "eval",
        "--backends",
        "torch",
        "--tasks",
        "undock",
        "--seeds",
        "1",
        "--policy",
        "{f}",
        "--out",
        "{d}/eval",
        "--no-figures",
        "--no-progress",
    ],
    "finetune": ["finetune", "--policy", "{f}", "--out", "{d}/ft.net"],
    "sweep": ["sweep", "--policy", "{f}", "--out", "{d}/sweep"],
}
"""Every command that reads a checkpoint, each run on every hostile checkpoint."""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--netx", type=int, default=160, help="damaged netx files (half each layout)")
    parser.add_argument("--checkpoints", type=int, default=60, help="damaged checkpoints (at most all cases)")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds a run may take")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--hostile", action="store_true", help="also every hostile checkpoint and netx file (issue 28)"
    )
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON lines here")
    parser.add_argument(
        "--fork", action="store_true", help="fork each run from this process (shared imports)"
    )
    args = parser.parse_args()
    runner = run_command
    if args.fork:
        preload()
        runner = run_forked
    from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY

    work = Path(tempfile.mkdtemp(prefix="damage-"))
    v2 = v2_copy(DEFAULT_NET, work / "v2.net")
    files = []
    for src, tag, n in ((DEFAULT_NET, "v1", args.netx - args.netx // 2), (v2, "v2", args.netx // 2)):
        files += [
            ("netx", f"{tag}:{name}", src, make) for name, make in sample(netx_cases(src), n, args.seed)
        ]
    ckpts = sample(checkpoint_cases(DEFAULT_POLICY), args.checkpoints, args.seed)
    files += [("ckpt", name, DEFAULT_POLICY, make) for name, make in ckpts]
    marker = work / "MARKER"
    if args.hostile:
        (work / "outside").mkdir()
        files += [("netx", f"hostile:{n}", DEFAULT_NET, m) for n, m in hostile_netx_cases(work / "outside")]
        files += [("ckpt", f"hostile:{n}", DEFAULT_POLICY, m) for n, m in hostile_checkpoint_cases(marker)]
    runs = []
    for i, (kind, name, src, make) in enumerate(files):
        d = work / f"case{i}"
        d.mkdir()
        path = d / ("damaged.pt" if kind == "ckpt" else "damaged.net")
        make(src, path)
        commands = NETX_COMMANDS if kind == "netx" else CHECKPOINT_COMMANDS
        if name.startswith("hostile:"):  # every command on every hostile file
            every = (
                HOSTILE_CHECKPOINT_COMMANDS if kind == "ckpt" else {k: a for k, (a, _) in commands.items()}
            )
            runs += [(label, name, [a.format(f=path, d=d) for a in argv]) for label, argv in every.items()]
            continue
        for label, (argv, fraction) in commands.items():
            of_kind = [j for j, f in enumerate(files) if f[0] == kind]
            position = of_kind.index(i)
            if int(position * fraction) != int((position + 1) * fraction):  # every (1/fraction)-th file
                runs.append((label, name, [a.format(f=path, d=d) for a in argv]))
    out = open(args.out, "w") if args.out else None
    table: dict[str, Counter] = defaultdict(Counter)
    slowest: dict[str, float] = defaultdict(float)

    def one(run):
        label, name, argv = run
        rc, output, seconds = runner(argv, args.timeout)
        why = "no answer" if rc is None else outcome_ok(rc, output)
        if name.startswith("hostile:") and why is None and rc != 2:
            why = "hostile file accepted"
        if marker.exists():
            why = "payload ran"
        return label, name, rc, why, seconds, output.strip().splitlines()[-1:] if output.strip() else []

    with ThreadPoolExecutor(args.jobs) as pool:
        for label, name, rc, why, seconds, last in pool.map(one, runs):
            table[label]["handled" if why is None else why.split(" (")[0]] += 1
            table[label][f"exit {rc}"] += 1
            slowest[label] = max(slowest[label], seconds)
            line = json.dumps(
                {
                    "command": label,
                    "case": name,
                    "rc": rc,
                    "problem": why,
                    "s": round(seconds, 1),
                    "last": last,
                }
            )
            print(line, flush=True)
            if out:
                out.write(line + "\n")
                out.flush()
    for label, counts in table.items():
        total = sum(v for k, v in counts.items() if not k.startswith("exit"))
        print(
            f"{label}: {counts['handled']} of {total} handled; {dict(counts)}; slowest {slowest[label]:.1f} s"
        )
    return (
        0
        if all(
            c["handled"] == sum(v for k, v in c.items() if not k.startswith("exit")) for c in table.values()
        )
        else 1
    )


if __name__ == "__main__":
    sys.exit(main())
