"""The units of ``neuroflyer study``: one (training seed, stage) each, run as a ``neuroflyer`` command.

A unit is the command line a user would type for that stage (``train`` with the shipped training command,
``export`` with the default recipe, ``eval`` on held-out goals, ``eval --stress``), run as its own process
with its output in a log file, so that the same unit runs alike here, in a worker process or as a Ray task on
another machine (the study folder must then be on a shared file system). A unit that finishes writes a marker,
``done/<stage>.json``, holding its command line and the sha256 of its outputs; a unit is done when its marker
names the command it would run and its outputs are unchanged. A training run stopped part-way resumes from its
last checkpoint; a marker that names another command line is refused (the folder belongs to another study).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from neuroflyer import atomic
from neuroflyer.errors import NeuroflyerError
from neuroflyer.paths import file_sha256
from neuroflyer.signals import exec_dies_with_parent

STAGES = ("train", "export", "eval", "stress")
"""The stages of one training seed, in order; each needs the one before (eval and stress need export)."""
SHIPPED = "shipped"
"""The label of the shipped policy and SDNN, evaluated beside the study's seeds (no train or export)."""


class StudyError(NeuroflyerError):
    """A study that cannot start (a bad option, a folder of another study) or a unit that failed."""


@dataclass(frozen=True)
class StudySettings:
    """What every unit of a study is run with."""

    out: Path
    """The study folder."""
    num_envs: int = 1024
    """Robots per PPO iteration (the shipped training command's)."""
    iterations: int = 800
    """PPO iterations (the shipped training command's)."""
    eval_seeds: int = 100
    """Held-out goals per task for Table I."""
    stress_seeds: int = 100
    """Episodes per task and row of the stress suite."""
    seed_offset: int = 100_000
    """First goal seed of both evaluations; training and calibration never draw these."""
    backends: tuple[str, ...] = ("torch", "emulator")
    """The ANN and the SDNN (the emulator is bit for bit the Lava closed loop, ``neuroflyer verify``)."""
    threads: int = 1
    """CPU threads of each unit's process (torch and BLAS)."""


@dataclass(frozen=True)
class Unit:
    """One stage of one seed."""

    label: str
    """The training seed, or ``SHIPPED``."""
    stage: str
    """One of ``STAGES``."""
    argv: tuple[str, ...]
    """The ``neuroflyer`` command line (without ``neuroflyer``)."""
    outputs: tuple[str, ...]
    """The files it writes that the next stages and the report read."""
    folder: str
    """The seed's folder (its ``done/`` and ``logs/``)."""
    threads: int = 1
    """``StudySettings.threads``."""

    @property
    def name(self) -> str:
        return f"{'seed ' + self.label if self.label != SHIPPED else SHIPPED} {self.stage}"

    @property
    def marker(self) -> Path:
        return Path(self.folder) / "done" / f"{self.stage}.json"

    @property
    def log(self) -> Path:
        return Path(self.folder) / "logs" / f"{self.stage}.log"


def seed_folder(out: Path, label: str) -> Path:
    return Path(out) / (label if label == SHIPPED else f"seed-{label}")


def units_of(settings: StudySettings, label: str, policy: Path | None = None, net: Path | None = None):
    """The units of one seed (``label`` a training seed) or of the shipped files (``SHIPPED``), in order."""
    s = settings
    folder = seed_folder(s.out, label)
    units = []
    if label != SHIPPED:
        run = folder / "train"
        policy, net = run / "policy.pt", folder / "sdnn.net"
        train = ["train", "--num-envs", s.num_envs, "--iterations", s.iterations, "--seed", label]
        train += ["--torch-threads", 1, "--out", run]
        units.append(("train", train, [policy]))
        units.append(("export", ["export", "--policy", policy, "--out", net], [net]))
    held_out = [
        "--tasks",
        "undock,random",
        "--seed-offset",
        s.seed_offset,
        "--backends",
        ",".join(s.backends),
    ]
    files = [*(["--policy", policy] if policy else []), *(["--net", net] if net else [])]
    quiet = ["--no-progress", "--workers", 1]
    evaluate = ["eval", *held_out, "--seeds", s.eval_seeds, *files, "--out", folder / "eval"]
    units.append(("eval", [*evaluate, "--no-figures", *quiet], [folder / "eval" / "results.json"]))
    stress = ["eval", "--stress", *held_out, "--seeds", s.stress_seeds, *files, "--out", folder / "stress"]
    units.append(("stress", [*stress, *quiet], [folder / "stress" / "stress.json"]))
    return [
        Unit(label, stage, tuple(str(a) for a in argv), tuple(str(p) for p in out), str(folder), s.threads)
        for stage, argv, out in units
    ]


# ------------------------------------------------------------------------------------------------ done or not
def is_done(unit: Unit) -> bool:
    """The unit's marker names its command line and its outputs' current digests.

    Raises:
        StudyError: the marker names another command line (the folder holds another study's run).
    """
    try:
        record = json.loads(unit.marker.read_text())
    except (OSError, ValueError):
        return False
    if record.get("argv") != list(unit.argv):
        raise StudyError(
            f"{unit.marker}: {unit.name} was run as 'neuroflyer {' '.join(record.get('argv') or [])}', not as "
            f"this study would run it; give a new --out"
        )
    digests = record.get("outputs") or {}
    return all(Path(p).is_file() and digests.get(p) == file_sha256(p) for p in unit.outputs)


# ------------------------------------------------------------------------------------------------ running
def run_unit(unit: Unit) -> dict:
    """Run one unit to its marker; returns ``{"unit", "seconds", "commands"}``. Module-level for the workers.

    Raises:
        StudyError: the command failed (its exit status and the last lines of its log).
    """
    t0 = time.perf_counter()
    commands = []
    for argv in _commands(unit):
        commands.append(argv)
        rc = _run(argv, unit)
        if rc != 0:
            tail = _tail(unit.log, 3)
            raise StudyError(f"{unit.name}: 'neuroflyer {' '.join(argv)}' exited {rc}; {unit.log}: {tail}")
    missing = [p for p in unit.outputs if not Path(p).is_file()]
    if missing:
        raise StudyError(f"{unit.name}: finished without writing {', '.join(missing)}; see {unit.log}")
    record = {"argv": list(unit.argv), "outputs": {p: file_sha256(p) for p in unit.outputs}, "ran": commands}
    unit.marker.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(unit.marker, json.dumps(record, indent=2))
    return {"unit": unit.name, "seconds": time.perf_counter() - t0, "commands": commands}


def _commands(unit: Unit) -> list[list[str]]:
    """The command lines that bring the unit to done from what its folder holds now."""
    argv = list(unit.argv)
    if unit.stage != "train":
        # export and the stress suite replace their own files; eval keeps the episodes it has flown.
        flown = Path(argv[argv.index("--out") + 1]) / "episodes.jsonl"
        return [[*argv, "--resume"] if unit.stage == "eval" and flown.is_file() else argv]
    run = Path(argv[argv.index("--out") + 1])
    iterations = int(argv[argv.index("--iterations") + 1])
    checkpoints = sorted(_checkpoints(run).items())
    if not checkpoints:
        return [argv]
    last_it, last = checkpoints[-1]
    policy = Path(unit.outputs[0])
    if last_it >= iterations - 1:
        return [] if policy.is_file() else [["trim", str(last), str(policy)]]
    left = iterations - 1 - last_it
    resumed = [*argv, "--resume", str(last)]
    resumed[resumed.index("--iterations") + 1] = str(left)
    return [resumed]


def _checkpoints(run: Path) -> dict[int, Path]:
    found = {}
    for path in run.glob("model_*.pt") if run.is_dir() else ():
        match = re.fullmatch(r"model_(\d+)\.pt", path.name)
        if match:
            found[int(match.group(1))] = path
    return found


def _run(argv: list[str], unit: Unit) -> int:
    """One command in its own process, its output appended to the unit's log; it dies with this process."""
    if argv[0] == "trim":
        command = [sys.executable, "-m", "neuroflyer.models.trim", *argv[1:]]
    else:
        command = [sys.executable, "-m", "neuroflyer.apps.cli", *argv]
    threads = str(unit.threads)
    env = {
        **os.environ,
        "OMP_NUM_THREADS": threads,
        "MKL_NUM_THREADS": threads,
        "OPENBLAS_NUM_THREADS": threads,
    }
    unit.log.parent.mkdir(parents=True, exist_ok=True)
    with open(unit.log, "ab") as log:
        log.write(f"$ neuroflyer {' '.join(argv)}\n".encode())
        log.flush()
        proc = subprocess.Popen(
            command,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            preexec_fn=exec_dies_with_parent(),
        )
        try:
            return proc.wait()
        except BaseException:
            # Stopped here (Ctrl-C, SIGTERM): the command gets SIGTERM and saves what it finished (a training
            # run its last iteration), then is killed if it does not end.
            _stop(proc)
            raise


def _stop(proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _tail(path: Path, n: int) -> str:
    try:
        lines = [line for line in path.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return "(no log)"
    return " | ".join(lines[-n:]) or "(empty log)"


def last_line(path: Path) -> str:
    """The log's last line, for progress (long lines shortened)."""
    line = _tail(path, 1)
    return line if len(line) <= 140 else line[:137] + "..."
