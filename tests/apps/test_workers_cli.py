"""``--workers`` and ``--ray`` on ``eval``, ``eval --stress`` and ``demo``: the files a serial run writes, record
for record (wall-clock figures apart); a stopped parallel run leaves no worker, Lava child or shared-memory
segment, and ``--resume`` after it completes the serial file; Loihi 2 stays serial."""

from __future__ import annotations

import dataclasses
import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from lava_probe import neuroflyer_command, probe
from same_results import episodes, results, strip_timing

from neuroflyer.apps.cli import main
from neuroflyer.workers import WorkerPlan

STEPS = 40
"""Control steps of the shortened episodes flown in-process."""


@pytest.fixture
def short(monkeypatch):
    """Every evaluation episode of an in-process command STEPS control steps long (forked workers inherit it)."""
    import neuroflyer.envs as envs

    real = envs.eval_env_config
    monkeypatch.setattr(
        envs,
        "eval_env_config",
        lambda task, **kw: dataclasses.replace(real(task, **kw), episode_length=STEPS),
    )


def _eval(out: Path, *args) -> None:
    assert main(["eval", "--no-progress", "--no-figures", "--out", str(out), *args]) == 0


def _same(a: Path, b: Path) -> None:
    ea, eb = episodes(a), episodes(b)
    assert ea and ea == eb
    assert results(a) == results(b)


def test_batched_backends_on_two_workers_write_the_serial_files(short, tmp_path):
    # 30 seeds: two chunks (25 and 5) per backend and task, so the two workers share every job
    args = ["--backends", "pd,torch,emulator", "--tasks", "undock,random", "--seeds", "30"]
    _eval(tmp_path / "serial", *args, "--workers", "1")
    _eval(tmp_path / "two", *args, "--workers", "2")
    _same(tmp_path / "serial", tmp_path / "two")
    seeds = [(r["backend"], r["task"], r["seed"]) for r in episodes(tmp_path / "two")]
    assert seeds == [
        (b, t, s) for b in ("pd", "torch", "emulator") for t in ("undock", "random") for s in range(30)
    ]


def test_lava_episodes_on_two_workers_write_the_serial_files(short, tmp_path):
    args = ["--backends", "lava-cpu", "--tasks", "undock,random", "--seeds", "2"]
    _eval(tmp_path / "serial", *args, "--workers", "1")
    _eval(tmp_path / "two", *args, "--workers", "2")
    _same(tmp_path / "serial", tmp_path / "two")


def test_the_demo_on_two_workers_writes_the_serial_files(short, tmp_path, capsys):
    for name, workers in (("serial", "1"), ("two", "2")):
        assert (
            main(
                ["demo", "--seeds", "1", "--no-progress", "--out", str(tmp_path / name), "--workers", workers]
            )
            == 0
        )
    _same(tmp_path / "serial", tmp_path / "two")


def test_the_stress_suite_on_two_workers_is_the_serial_one():
    from neuroflyer.apps.stress import fly_suite

    def suite(workers):
        kwargs = dict(tasks=("undock", "random"), progress=None, episode_length=20, workers=workers)
        return strip_timing(fly_suite(["pd", "emulator"], [100000, 100001, 100002], **kwargs))

    serial = suite(None)
    assert serial["rows"] and suite(WorkerPlan(workers=2)) == serial


def test_loihi2_stays_serial(tmp_path, capsys):
    with pytest.raises(SystemExit):  # --workers 0: refused by its bound
        main(["eval", "--workers", "0", "--out", str(tmp_path / "x")])
    capsys.readouterr()
    rc = main(["eval", "--backends", "loihi2", "--workers", "2", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "one board" in err[0], err


def test_ray_asked_for_without_ray_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    rc = main(["eval", "--backends", "pd", "--ray", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pip install 'ray==" in err[0], err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("address", ["bogus::", "127.0.0.1:{closed}"])
def test_a_bad_or_dead_ray_address_is_one_line_and_exit_2_and_creates_nothing(tmp_path, capsys, address):
    pytest.importorskip("ray")
    address = address.format(closed=_free_port())  # bound and closed again: nothing listens there
    out = tmp_path / "x"
    rc = main(["eval", "--backends", "pd", "--seeds", "1", "--ray", address, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and address in err[0], err
    assert not out.exists()  # refused before the folder (and its lock file) was made


# ------------------------------------------------------------------------------- stops and --resume
LAVA_EVAL = ["eval", "--backends", "lava-cpu", "--tasks", "undock", "--seeds", "4", "--workers", "2"]
BOTH_RUNNING = 2 + 2 * 6
"""Forked processes once both workers' Lava runs are up: the two workers and each run's forks
(``test_lava_runtime.FLY_FORKS``: its model processes, runtime service and shared-memory manager)."""


def _stopped(tmp_path, signum):
    result = probe([*LAVA_EVAL, "--out", str(tmp_path / "eval")], signum, tmp_path, BOTH_RUNNING, delay_s=0.3)
    assert result.forked_at_signal >= BOTH_RUNNING and result.shm_at_signal, "not mid-run"
    assert result.left == [], f"left running: {result.left}\n{result.output}"
    assert result.shm_left == [], f"shared memory left: {result.shm_left}\n{result.output}"
    assert "Traceback" not in result.output, result.output
    if signum != signal.SIGKILL:
        assert result.returncode == 128 + signum, result.output


def test_sigterm_of_a_parallel_lava_eval_leaves_nothing(tmp_path):
    _stopped(tmp_path, signal.SIGTERM)


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGHUP, signal.SIGKILL], ids=lambda s: s.name)
def test_a_stopped_parallel_lava_eval_leaves_nothing(tmp_path, signum):
    _stopped(tmp_path, signum)


@pytest.mark.slow  # about 100 s here: three evaluations of 300 full-length episodes
def test_resume_after_a_stopped_parallel_run_completes_the_serial_file(tmp_path):
    args = ["eval", "--backends", "pd,emulator", "--tasks", "random", "--seeds", "150", "--no-figures"]
    out = str(tmp_path / "stopped")
    result = probe([*args, "--workers", "2", "--out", out], signal.SIGTERM, tmp_path, children=2, delay_s=4.0)
    assert result.returncode == 128 + signal.SIGTERM, result.output
    flown = len(episodes(tmp_path / "stopped"))
    assert 0 < flown < 300, f"{flown} episodes: the stop did not come mid-run"
    cmd = neuroflyer_command()
    subprocess.run([*cmd, *args, "--workers", "2", "--resume", "--out", out], check=True, capture_output=True)
    serial = str(tmp_path / "serial")
    subprocess.run([*cmd, *args, "--workers", "1", "--out", serial], check=True, capture_output=True)
    assert episodes(tmp_path / "stopped") == episodes(tmp_path / "serial")


# ------------------------------------------------------------------------------------------------ Ray
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_eval_on_a_local_ray_cluster_writes_the_serial_files(tmp_path):
    pytest.importorskip("ray")
    args = ["--backends", "pd,torch", "--tasks", "random", "--seeds", "30"]
    _eval(tmp_path / "serial", *args, "--workers", "1")
    _eval(tmp_path / "ray", *args, "--workers", "2", "--ray")
    _same(tmp_path / "serial", tmp_path / "ray")


@pytest.mark.slow
def test_eval_joins_a_ray_cluster_started_apart_and_writes_the_serial_files(tmp_path):
    pytest.importorskip("ray")
    ray_bin = str(Path(sys.executable).parent / "ray")
    port = _free_port()
    subprocess.run(
        [ray_bin, "start", "--head", "--num-cpus", "2", "--port", str(port), "--include-dashboard", "false"],
        check=True,
        capture_output=True,
    )
    try:
        args = ["--backends", "pd,lava-cpu", "--tasks", "undock", "--seeds", "2"]
        _eval(tmp_path / "serial", *args, "--workers", "1")
        _eval(tmp_path / "ray", *args, "--ray", f"127.0.0.1:{port}")
        _same(tmp_path / "serial", tmp_path / "ray")
        manifest = json.loads((tmp_path / "ray" / "run.json").read_text())
        assert manifest["command"] == "eval"
    finally:
        subprocess.run([ray_bin, "stop", "--force"], capture_output=True)
