"""``neuroflyer eval``: bad input is one line and exit 2 before anything flies; a stopped run keeps its episodes."""

import dataclasses
import json

import pytest

from neuroflyer.apps.cli import main
from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY
from neuroflyer.paths import file_sha256

FAST = ["--backends", "pd", "--no-progress", "--no-figures"]


def run_eval(capsys, *args):
    try:
        rc = main(["eval", *args])
    except SystemExit as exc:  # refused by an option's bound (apps.bounds), in argparse
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--seeds", "0"], "--seeds: expected an integer >= 1 and <= 100000"),
        (["--seeds", "-3"], "--seeds: expected an integer >= 1 and <= 100000"),
        (["--seed-offset", "-1"], "--seed-offset: expected an integer >= 0"),
        (["--tasks", "undock,dock"], "unknown task dock"),
        (["--backends", "pd,gpu"], "unknown backend gpu"),
        (["--mass-scale", "0"], "--mass-scale: expected a number > 0 and <= 1e+06"),
        (["--thrust-scale", "nan"], "--thrust-scale: expected a number > 0 and <= 1e+06"),
        (["--backends", "pd,loihi2"], "lava-loihi"),
        (["--backends", "torch", "--policy", str(DEFAULT_NET)], "torch checkpoint"),
        (["--backends", "emulator", "--net", str(DEFAULT_POLICY)], str(DEFAULT_POLICY)),
    ],
)
def test_bad_input_is_one_line_and_exit_2_before_anything(capsys, tmp_path, args, message):
    out = tmp_path / "out"
    rc, err = run_eval(capsys, "--out", str(out), *args)
    assert rc == 2 and len(err) == 1 and err[0].startswith("neuroflyer eval: ") and message in err[0], err
    assert not out.exists()  # refused before the output directory, let alone a flight


def test_output_paths_are_checked_first(capsys, tmp_path, monkeypatch):
    a_file = tmp_path / "f"
    a_file.write_text("")
    for out, message in ((a_file, "is a file"), (a_file / "d", "lies under")):
        rc, err = run_eval(capsys, *FAST, "--out", str(out))
        assert rc == 2 and len(err) == 1 and message in err[0], err
    monkeypatch.chdir("/proc")  # a working directory nobody can write, even root
    rc, err = run_eval(capsys, *FAST)
    assert rc == 2 and len(err) == 1 and "cannot write to output directory" in err[0], err


def test_cuda_without_a_gpu_is_refused(capsys, tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    rc, err = run_eval(capsys, "--backends", "torch", "--device", "cuda", "--out", str(tmp_path / "o"))
    assert rc == 2 and len(err) == 1 and "--device cuda" in err[0]


def test_a_report_is_refused_without_overwrite(capsys, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.json").write_text("{}")
    (out / "mine.txt").write_text("keep")
    rc, err = run_eval(capsys, *FAST, "--out", str(out))
    assert rc == 2 and "already holds a report" in err[0]
    rc, _ = run_eval(capsys, *FAST, "--seeds", "1", "--out", str(out), "--overwrite")
    assert rc == 0 and (out / "mine.txt").read_text() == "keep"
    assert json.loads((out / "results.json").read_text())["results"][0]["num_episodes"] == 1


def test_ctrl_c_keeps_what_finished_and_resume_flies_the_rest(capsys, tmp_path, monkeypatch):
    from neuroflyer.apps.report import flights

    flown = []
    original = flights._Flight._fly_batched

    def fly_then_interrupt(self, job, seeds):
        if flown and not self.options.net:  # the second job: Ctrl-C
            raise KeyboardInterrupt
        flown.append((job.task, list(seeds)))
        return original(self, job, seeds)

    monkeypatch.setattr(flights._Flight, "_fly_batched", fly_then_interrupt)
    out = tmp_path / "out"
    serial = ["--workers", "1"]  # the patched flights run in this process (parallel stops: test_workers_cli)
    rc, err = run_eval(capsys, *FAST, *serial, "--seeds", "2", "--out", str(out))
    assert rc == 130 and any("finished episode(s)" in line for line in err)
    results = json.loads((out / "results.json").read_text())["results"]
    assert [(r["task"], r["num_episodes"]) for r in results] == [("undock", 2)]

    monkeypatch.setattr(flights._Flight, "_fly_batched", original)
    calls = []
    monkeypatch.setattr(
        flights._Flight,
        "_fly_batched",
        lambda self, job, seeds: calls.append(job.task) or original(self, job, seeds),
    )
    rc, _ = run_eval(capsys, *FAST, *serial, "--seeds", "2", "--out", str(out), "--resume")
    assert rc == 0 and calls == ["random"]  # undock's two episodes were already there
    results = json.loads((out / "results.json").read_text())["results"]
    assert [(r["task"], r["num_episodes"]) for r in results] == [("undock", 2), ("random", 2)]


def test_a_failed_lava_run_keeps_its_partial_episode(capsys, tmp_path, monkeypatch):
    from neuroflyer.envs import eval_env_config, fly
    from neuroflyer.lava_runtime import LavaRunError
    from neuroflyer.models.pd import PDController
    from neuroflyer.processes import closed_loop

    cfg = eval_env_config("undock")
    partial = dataclasses.replace(fly(PDController(cfg), cfg, [0], steps=5)[0], episode_length=200)

    def diverge(backend, net, env_cfg, seeds, **kw):
        err = LavaRunError("SimulationDiverged: the simulation diverged (non-finite state) at control step 5")
        err.episodes = [partial]
        raise err

    monkeypatch.setattr(closed_loop, "fly_lava_episodes", diverge)
    out = tmp_path / "out"
    rc, err = run_eval(
        capsys, "--backends", "pd,lava-cpu", "--tasks", "undock", "--seeds", "1", *FAST[2:], "--out", str(out)
    )
    assert rc == 2 and "diverged" in err[-1]
    doc = json.loads((out / "results.json").read_text())
    by = {r["backend"]: r for r in doc["results"]}
    assert by["pd"]["num_episodes"] == 1
    assert by["lava-cpu"]["num_episodes"] == 0 and by["lava-cpu"]["partial_seeds"] == [0]
    assert "Partial run" in (out / "report.md").read_text()


@pytest.mark.slow
def test_demo_flies_lava_and_prints_both_tables(capsys, tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--seeds", "1", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert (
        "**Table I" in printed
        and "**Table II" in printed
        and "SDNN, Lava Loihi2SimCfg (CPU) | undock" in printed
    )
    assert f"report: {out}" in printed
    files = json.loads((out / "results.json").read_text())["config"]["files"]
    assert files["net"] == {"path": "models/policies/astrobee_sdnn.net", "sha256": file_sha256(DEFAULT_NET)}
    assert files["policy"]["sha256"] == file_sha256(DEFAULT_POLICY)
    assert main(["demo", "--seeds", "1", "--out", str(out), "--no-progress"]) == 0  # its own report: replaced


@pytest.mark.slow
def test_sigterm_writes_the_report_of_what_finished(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "neuroflyer.apps.cli", "eval", *FAST, "--seeds", "3000", "--out", str(out)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "episodes.jsonl").exists() or not (out / "episodes.jsonl").stat().st_size:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    done = json.loads((out / "results.json").read_text())["results"][0]["num_episodes"]
    assert done > 0 and done == len((out / "episodes.jsonl").read_text().splitlines())
