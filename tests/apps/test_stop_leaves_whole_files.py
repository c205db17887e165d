"""Issue 22: SIGTERM or SIGKILL at ten moments of ``sweep``, ``export``, ``finetune`` and ``train`` never leaves
a file under its final name that fails to load (temporaries are hidden ``.<stem>.<pid>.tmp<suffix>`` names)."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from neuroflyer.models.shipped import DEFAULT_POLICY

MOMENTS = 10
P = str(DEFAULT_POLICY)
FAST = ["--calibration-obs", "{obs}", "--greedy-scales", "--no-neuron-scales"]
"""Calibration from a file and no scale search: the stops are what is tested, not the conversion."""
COMMANDS = {
    "export": ["export", "--policy", P, "--out", "{d}/a.net", *FAST],
    "sweep": ["sweep", "--policy", P, "--thresholds", "0.1", "--seeds", "1", *FAST, "--out", "{d}/sweep"],
    "finetune": ["finetune", "--policy", P, "--out", "{d}/f.net", *FAST, "--rounds", "1", "--episodes", "4"]
    + ["--epochs", "1"],
    "train": ["train", "--num-envs", "16", "--iterations", "6", "--torch-threads", "1", "--out", "{d}/run"],
}
TEMPORARY = re.compile(r"\..+\.\d+\.tmp.*")
NOT_OURS = ("events.out.tfevents",)
"""TensorBoard's append-only event log (rsl-rl's writer), not a file the project writes whole."""


def start(name, folder):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    args = [a.format(d=folder, obs=folder.parent / "obs.npy") for a in COMMANDS[name]]
    cmd = [sys.executable, "-m", "neuroflyer.apps.cli", *args]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)


def load(path: Path) -> None:
    """Raise unless ``path`` is a whole file of its kind."""
    if path.suffix == ".net":
        from neuroflyer.netx.metadata import read_metadata
        from neuroflyer.netx.network import load_network

        load_network(path)
        assert read_metadata(path).report, f"{path}: no report (a conversion that did not finish)"
    elif path.suffix == ".pt":
        from neuroflyer.train.checkpoint import read_training_checkpoint

        read_training_checkpoint(path)
    elif path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".png":
        import matplotlib.image

        matplotlib.image.imread(path)


def save_observations(path: Path) -> None:
    if path.exists():
        return
    import numpy as np

    from neuroflyer.apps.calibration import CALIBRATION_SEED0, record_observations
    from neuroflyer.models.actor import load_policy

    actor = load_policy(DEFAULT_POLICY).actor
    np.save(path, record_observations(actor, range(CALIBRATION_SEED0, CALIBRATION_SEED0 + 4)))


def final_files(folder: Path) -> tuple[list[Path], list[Path]]:
    finals, temporaries = [], []
    for p in sorted(folder.rglob("*")):
        if not p.is_file() or p.name == ".neuroflyer.lock" or p.name.startswith(NOT_OURS) or "git" in p.parts:
            continue
        (temporaries if TEMPORARY.fullmatch(p.name) else finals).append(p)
    return finals, temporaries


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """name -> (seconds, folder) of each command's uninterrupted run, made on first use."""
    runs = {}

    def run(name):
        if name not in runs:
            folder = tmp_path_factory.mktemp(f"{name}_whole")
            save_observations(folder.parent / "obs.npy")
            t0 = time.monotonic()
            whole = start(name, folder)
            _, err = whole.communicate(timeout=900)
            assert whole.returncode == 0, err
            runs[name] = (time.monotonic() - t0, folder)
        return runs[name]

    return run


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.parametrize("name", list(COMMANDS))
def test_a_stop_at_any_moment_leaves_only_whole_files(tmp_path, uninterrupted, name, sig):
    d, whole = uninterrupted(name)
    checked, left, codes = 0, 0, []
    print(f"\n{name}: the uninterrupted run took {d:.1f} s")
    for i in range(MOMENTS):
        folder = tmp_path / f"m{i}"
        if name == "train":  # a fresh run refuses a folder with checkpoints; its own saves are checked
            folder.mkdir()
        else:  # the finished run's files under their final names, to be replaced whole or not at all
            shutil.copytree(whole, folder, ignore=shutil.ignore_patterns(".*"))
        save_observations(folder.parent / "obs.npy")
        proc = start(name, folder)
        time.sleep(d * (i + 0.5) / MOMENTS)
        proc.send_signal(sig)
        proc.communicate(timeout=120)
        codes.append(proc.returncode)
        finals, temporaries = final_files(folder)
        for p in finals:
            load(p)
        checked += len(finals)
        left += len(temporaries)
        if sig == signal.SIGTERM:
            assert temporaries == [], temporaries  # a handled stop removes its own
    print(
        f"\n{name} {sig.name}: {MOMENTS} moments over {d:.1f} s, exit codes {codes}, {checked} files under final "
        f"names all load, {left} hidden temporaries left"
    )
