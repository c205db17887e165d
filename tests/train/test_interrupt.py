"""An interrupted run keeps every finished iteration and never writes the state of an unfinished one."""

import os
import signal
import subprocess
import sys
import threading

import pytest
import torch

from neuroflyer.train.config import TrainConfig
from neuroflyer.train.runner import train

# rsl-rl's PPO makes num_learning_epochs * num_mini_batches optimiser steps per iteration.
STEPS_PER_UPDATE = 5 * 4


def tiny(iterations, save_interval):
    return TrainConfig(
        num_envs=16, iterations=iterations, num_steps_per_env=8, save_interval=save_interval, torch_threads=1
    )


def assert_same_checkpoint(a_path, b_path):
    a, b = (torch.load(p, weights_only=False) for p in (a_path, b_path))
    assert a["iter"] == b["iter"]
    for key in a["model_state_dict"]:
        assert torch.equal(a["model_state_dict"][key], b["model_state_dict"][key]), key
    a_opt, b_opt = a["optimizer_state_dict"], b["optimizer_state_dict"]
    assert a_opt["param_groups"] == b_opt["param_groups"]
    for index, state in a_opt["state"].items():
        for name, value in state.items():
            assert torch.equal(value, b_opt["state"][index][name]), (index, name)
    a_block, b_block = a["infos"]["neuroflyer"], b["infos"]["neuroflyer"]
    assert a_block["curriculum"] == b_block["curriculum"]
    assert a_block["iteration"] == b_block["iteration"] == a["iter"]


@pytest.mark.parametrize("save_interval", [1, 100])
def test_ctrl_c_inside_an_update_saves_the_last_finished_iteration_unchanged(
    tmp_path, monkeypatch, save_interval
):
    reference = train(tiny(2, save_interval), tmp_path / "ref", command="test")
    assert reference.name == "model_1.pt"

    real_step = torch.optim.Adam.step
    count = {"n": 0}

    def step_then_interrupt(self, *args, **kwargs):
        out = real_step(self, *args, **kwargs)
        count["n"] += 1
        if count["n"] == 2 * STEPS_PER_UPDATE + 5:  # five steps into iteration 2's update
            raise KeyboardInterrupt
        return out

    monkeypatch.setattr(torch.optim.Adam, "step", step_then_interrupt)
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(tiny(10, save_interval), run, command="test")
    assert count["n"] == 2 * STEPS_PER_UPDATE + 5
    # model_1.pt is rsl-rl's periodic checkpoint (save_interval 1) or the interrupt's (100); either way it holds
    # iteration 1 as it finished, not the half-updated networks, and nothing claims iteration 2.
    expected = ["model_0.pt", "model_1.pt"]
    assert sorted(p.name for p in run.glob("model_*.pt")) == expected
    assert_same_checkpoint(run / "model_1.pt", reference)
    assert not [p.name for p in run.iterdir() if ".tmp" in p.name]


def test_ctrl_c_before_any_iteration_finished_saves_nothing(tmp_path, monkeypatch):
    def interrupt(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(torch.optim.Adam, "step", interrupt)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(3, 1), tmp_path, command="test")
    assert not list(tmp_path.glob("model_*.pt"))


def _train_until_signalled(out_dir, signum, after_iteration):
    cmd = [
        sys.executable,
        "-u",
        "-m",
        "neuroflyer.apps.cli",
        "train",
        "--num-envs",
        "16",
        "--iterations",
        "500",
    ]
    cmd += ["--torch-threads", "1", "--out", str(out_dir)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    watchdog = threading.Timer(120, proc.kill)
    watchdog.start()
    try:
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if line.startswith(f"it {after_iteration:4d}/"):
                proc.send_signal(signum)
                break
        _, err = proc.communicate()
    finally:
        watchdog.cancel()
    return proc.returncode, "".join(seen), err


@pytest.mark.parametrize("signum", [signal.SIGTERM, pytest.param(signal.SIGHUP, marks=pytest.mark.slow)])
def test_a_stop_signal_saves_what_finished_and_exits_with_128_plus_the_signal(tmp_path, signum):
    rc, out, err = _train_until_signalled(tmp_path / "run", signum, after_iteration=2)
    assert rc == 128 + signum, (rc, out[-2000:], err[-2000:])
    assert f"stopped by {signal.Signals(signum).name}" in err
    saved = sorted(int(p.stem.split("_")[1]) for p in (tmp_path / "run").glob("model_*.pt"))
    # model_0.pt is the periodic checkpoint; the last is the last iteration that finished before the signal.
    assert saved[0] == 0 and saved[-1] >= 2 and len(saved) == 2, saved
    assert f"interrupted: saved {tmp_path / 'run' / f'model_{saved[-1]}.pt'}" in err
    assert not [p for p in os.listdir(tmp_path / "run") if ".tmp" in p]
    # Training is deterministic: the same iteration of an uninterrupted run in this process is the same state.
    cfg = TrainConfig(num_envs=16, iterations=saved[-1] + 1, torch_threads=1)
    reference = train(cfg, tmp_path / "ref", command="test")
    assert_same_checkpoint(tmp_path / "run" / f"model_{saved[-1]}.pt", reference)
