"""The units of ``neuroflyer study``: one (training seed, stage) each, run as a ``neuroflyer`` command.

A unit is the command line a user would type for that stage (``train`` with the shipped training command,
``finetune`` with its defaults, as the shipped SDNN is made: ``export``'s ``ASTROBEE`` conversion, then the
DAgger stage; ``eval`` on held-out goals, ``eval --stress``), run as its own process
with its output in a log file, so that the same unit runs alike here, in a worker process or as a Ray task on
another machine (the study folder must then be on a shared file system). Every path a unit names is relative
to the study folder (made absolute only to run it), so a moved study folder resumes.

A unit that finishes writes a marker, ``done/<stage>.json``: its command line, the sha256 of its inputs (the
files of earlier stages it reads: convert the policy, the evaluations the policy and the SDNN) and of its
outputs. A unit is done when its marker names the command it would run, its inputs are the files it ran on and
its outputs are unchanged; so a replaced policy re-runs every stage after it. A marker that names another
command line is refused (the folder belongs to another study); a damaged marker (not JSON, not an object, of
another format) re-runs its unit. A training run stopped part-way resumes from its last checkpoint.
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

STAGES = ("train", "convert", "eval", "stress")
"""The stages of one training seed, in order; each needs the one before (eval and stress need convert)."""
SHIPPED = "shipped"
"""The label of the shipped policy and SDNN, evaluated beside the study's seeds (no train or convert)."""
MARKER_FORMAT = 2
"""``done/<stage>.json``'s ``format``: 2 names paths relative to the study folder and the inputs' sha256."""
PATH_OPTIONS = ("--out", "--policy", "--net", "--resume")
"""The options of a unit's command line whose value is a path (relative to the study folder)."""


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
    """One stage of one seed. Its paths (``argv``'s, ``inputs``, ``outputs``, ``folder``) are relative to
    ``root``."""

    label: str
    """The training seed, or ``SHIPPED``."""
    stage: str
    """One of ``STAGES``."""
    argv: tuple[str, ...]
    """The ``neuroflyer`` command line (without ``neuroflyer``), its paths relative to ``root``."""
    outputs: tuple[str, ...]
    """The files it writes that the next stages and the report read."""
    folder: str
    """The seed's folder (its ``done/`` and ``logs/``)."""
    threads: int = 1
    """``StudySettings.threads``."""
    inputs: tuple[str, ...] = ()
    """The files of earlier stages it reads (their sha256 go in its marker)."""
    root: str = "."
    """The study folder, as this run names it."""

    @property
    def name(self) -> str:
        return f"{'seed ' + self.label if self.label != SHIPPED else SHIPPED} {self.stage}"

    def path(self, relative: str) -> Path:
        """One of the unit's paths where this run finds it."""
        return Path(self.root) / relative

    @property
    def marker(self) -> Path:
        return self.path(self.folder) / "done" / f"{self.stage}.json"

    @property
    def log(self) -> Path:
        return self.path(self.folder) / "logs" / f"{self.stage}.log"

    def runnable(self, argv: list[str]) -> list[str]:
        """``argv`` (one of ``_commands``) with its paths made absolute, as it is run."""
        out = list(argv)
        for i, arg in enumerate(argv):
            if (i > 0 and argv[i - 1] in PATH_OPTIONS) or (argv[0] == "trim" and i > 0):
                out[i] = str(self.path(arg).absolute())
        return out


def seed_folder(out: Path, label: str) -> Path:
    return Path(out) / seed_name(label)


def seed_name(label: str) -> str:
    """The seed's folder inside the study folder."""
    return label if label == SHIPPED else f"seed-{label}"


def units_of(settings: StudySettings, label: str):
    """The units of one seed (``label`` a training seed) or of the shipped files (``SHIPPED``), in order."""
    s = settings
    folder = Path(seed_name(label))
    policy = net = None
    units = []
    if label != SHIPPED:
        run = folder / "train"
        policy, net = run / "policy.pt", folder / "sdnn.net"
        train = ["train", "--num-envs", s.num_envs, "--iterations", s.iterations, "--seed", label]
        train += ["--torch-threads", 1, "--out", run]
        units.append(("train", train, [], [policy]))
        units.append(("convert", ["finetune", "--policy", policy, "--out", net], [policy], [net]))
    held_out = [
        "--tasks",
        "undock,random",
        "--seed-offset",
        s.seed_offset,
        "--backends",
        ",".join(s.backends),
    ]
    reads = [p for p in (policy, net) if p is not None]
    files = [*(["--policy", policy] if policy else []), *(["--net", net] if net else [])]
    quiet = ["--no-progress", "--workers", 1]
    evaluate = ["eval", *held_out, "--seeds", s.eval_seeds, *files, "--out", folder / "eval"]
    units.append(("eval", [*evaluate, "--no-figures", *quiet], reads, [folder / "eval" / "results.json"]))
    stress = ["eval", "--stress", *held_out, "--seeds", s.stress_seeds, *files, "--out", folder / "stress"]
    units.append(("stress", [*stress, *quiet], reads, [folder / "stress" / "stress.json"]))
    return [
        Unit(
            label,
            stage,
            tuple(str(a) for a in argv),
            tuple(str(p) for p in out),
            str(folder),
            s.threads,
            tuple(str(p) for p in reads_),
            str(s.out),
        )
        for stage, argv, reads_, out in units
    ]


# ------------------------------------------------------------------------------------------------ done or not
def is_done(unit: Unit) -> bool:
    """The unit's marker names its command line, its inputs' and its outputs' current digests.

    Raises:
        StudyError: the marker names another command line (the folder holds another study's run).
    """
    try:
        record = json.loads(unit.marker.read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(record, dict) or record.get("format") != MARKER_FORMAT:
        return False  # damaged, or written before paths were relative: the unit runs again
    argv = record.get("argv")
    if not isinstance(argv, list) or not all(isinstance(a, str) for a in argv):
        return False
    if argv != list(unit.argv):
        raise StudyError(
            f"{unit.marker}: {unit.name} was run as 'neuroflyer {' '.join(argv)}', not as this study would run "
            f"it; give a new --out"
        )
    return _same_files(unit, record.get("inputs"), unit.inputs) and _same_files(
        unit, record.get("outputs"), unit.outputs
    )


def _same_files(unit: Unit, digests, files: tuple[str, ...]) -> bool:
    if not isinstance(digests, dict) or set(digests) != set(files):
        return False
    return all(unit.path(p).is_file() and digests[p] == file_sha256(unit.path(p)) for p in files)


def _digests(unit: Unit, files: tuple[str, ...]) -> dict[str, str]:
    return {p: file_sha256(unit.path(p)) for p in files}


# ------------------------------------------------------------------------------------------------ running
def run_unit(unit: Unit) -> dict:
    """Run one unit to its marker; returns ``{"unit", "seconds", "commands"}``. Module-level for the workers.

    Raises:
        StudyError: the command failed (its exit status and the last lines of its log).
    """
    t0 = time.perf_counter()
    missing = [p for p in unit.inputs if not unit.path(p).is_file()]
    if missing:
        raise StudyError(f"{unit.name}: its input {', '.join(missing)} is missing in {unit.root}")
    inputs = _digests(unit, unit.inputs)  # before it runs: what it ran on
    commands = []
    for argv in _commands(unit):
        commands.append(argv)
        rc = _run(unit.runnable(argv), unit)
        if rc != 0:
            tail = _tail(unit.log, 3)
            raise StudyError(f"{unit.name}: 'neuroflyer {' '.join(argv)}' exited {rc}; {unit.log}: {tail}")
    missing = [p for p in unit.outputs if not unit.path(p).is_file()]
    if missing:
        raise StudyError(f"{unit.name}: finished without writing {', '.join(missing)}; see {unit.log}")
    record = {
        "format": MARKER_FORMAT,
        "argv": list(unit.argv),
        "inputs": inputs,
        "outputs": _digests(unit, unit.outputs),
        "ran": commands,
    }
    unit.marker.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(unit.marker, json.dumps(record, indent=2))
    return {"unit": unit.name, "seconds": time.perf_counter() - t0, "commands": commands}


def _commands(unit: Unit) -> list[list[str]]:
    """The command lines that bring the unit to done from what its folder holds now (paths relative to the
    study folder, as in ``unit.argv``)."""
    argv = list(unit.argv)
    out = argv[argv.index("--out") + 1]
    if unit.stage != "train":
        # convert and the stress suite replace their own files; eval keeps the episodes it has flown.
        flown = unit.path(out) / "episodes.jsonl"
        return [[*argv, "--resume"] if unit.stage == "eval" and flown.is_file() else argv]
    iterations = int(argv[argv.index("--iterations") + 1])
    checkpoints = sorted(_checkpoints(unit.path(out)).items())
    if not checkpoints:
        return [argv]
    last_it, name = checkpoints[-1]
    last = str(Path(out) / name)
    policy = unit.outputs[0]
    if last_it >= iterations - 1:
        return [] if unit.path(policy).is_file() else [["trim", last, policy]]
    left = iterations - 1 - last_it
    resumed = [*argv, "--resume", last]
    resumed[resumed.index("--iterations") + 1] = str(left)
    return [resumed]


def _checkpoints(run: Path) -> dict[int, str]:
    """The checkpoints in ``run`` by iteration, by name."""
    found = {}
    for path in run.glob("model_*.pt") if run.is_dir() else ():
        match = re.fullmatch(r"model_(\d+)\.pt", path.name)
        if match:
            found[int(match.group(1))] = path.name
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
