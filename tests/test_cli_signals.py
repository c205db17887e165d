"""Ctrl-C and SIGTERM at any moment after a command starts: exit 130 or 143 with one line, no traceback, no
process and no shared-memory segment left (``lava_probe.probe``), on every subcommand.

The handlers are installed first thing in ``main``, before the parser or any heavy import; a signal that lands
inside a C extension's import (numpy's ImportError) is still reported as the stop it is. Before ``main`` runs
(the interpreter's own start-up, a tenth of a second on an idle machine) Python's defaults apply.
"""

from __future__ import annotations

import signal

import pytest
from lava_probe import probe

from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY

P, N = str(DEFAULT_POLICY), str(DEFAULT_NET)
COMMAND_LINES = {
    "fly": ["fly", "--backend", "emulator"],
    "fly-lava": ["fly", "--backend", "lava-cpu"],
    "demo": ["demo", "--seeds", "1", "--out", "{tmp}/demo"],
    "eval": ["eval", "--backends", "emulator", "--seeds", "1", "--out", "{tmp}/eval", "--no-progress"],
    "train": ["train", "--num-envs", "16", "--iterations", "5", "--out", "{tmp}/run"],
    "export": ["export", "--policy", P, "--out", "{tmp}/x.net", "--calibration-seeds", "2"],
    "verify": ["verify", N],
    "finetune": [
        "finetune",
        "--policy",
        P,
        "--out",
        "{tmp}/ft.net",
        "--calibration-seeds",
        "2",
        "--rounds",
        "1",
    ],
    "sweep": ["sweep", "--policy", P, "--out", "{tmp}/sweep", "--seeds", "1", "--thresholds", "0.1"],
    "bench-env": ["bench", "env", "--num-envs", "256", "--steps", "200"],
    "bench-train": ["bench", "train", "--num-envs", "16", "--iterations", "1"],
    "bench-inference": ["bench", "inference", "--lava-steps", "20", "--seconds", "0.2"],
    "bench-lava": ["bench", "lava", "--steps", "20", "--repeats", "1"],
}
"""A run of each subcommand that lasts well beyond 2 s."""

EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}
LINE = {signal.SIGINT: "neuroflyer: interrupted", signal.SIGTERM: "neuroflyer: stopped by SIGTERM"}


def _signalled(name: str, signum: int, delay_s: float, tmp_path):
    args = [a.format(tmp=tmp_path) for a in COMMAND_LINES[name]]
    result = probe(args, signum, tmp_path, children=0, delay_s=delay_s)
    output = result.output
    assert "Traceback" not in output, output
    assert result.returncode == EXIT[signum], (result.returncode, output[-2000:])
    assert output.strip().splitlines()[-1] == LINE[signum], output[-2000:]
    assert not result.left and not result.shm_left, (result.left, result.shm_left)


@pytest.mark.parametrize(
    ("name", "signum", "delay_s"),
    [("finetune", signal.SIGINT, 1.0), ("sweep", signal.SIGTERM, 1.0), ("train", signal.SIGINT, 2.0)],
    ids=["finetune-INT-1s", "sweep-TERM-1s", "train-INT-2s"],
)
def test_a_stop_early_in_a_command_is_one_line_and_its_exit_status(name, signum, delay_s, tmp_path):
    _signalled(name, signum, delay_s, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("delay_s", [0.2, 0.5, 1.0, 2.0])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["INT", "TERM"])
@pytest.mark.parametrize("name", COMMAND_LINES)
def test_every_command_stopped_at_any_moment(name, signum, delay_s, tmp_path):
    _signalled(name, signum, delay_s, tmp_path)
