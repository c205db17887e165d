"""The safe Lava runner: the lava shim's version check, failures that name their cause, only the runtime's own
processes ended, stop signals honoured during start-up, and (in real ``neuroflyer`` subprocesses) no process
and no shared-memory segment left after SIGINT, SIGTERM, SIGHUP or SIGKILL, at start-up and mid-run."""

import importlib.metadata
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import psutil
import pytest
from lava_probe import linked, live_children, probe, unowned

from neuroflyer.compat import UnsupportedVersion
from neuroflyer.lava_runtime import LavaInterrupted, LavaRunError, LavaTerminated, run_graph
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.host import HostCodec
from neuroflyer.signals import Terminated, terminate_as_interrupt


def ring_graph(steps: int, data=None):
    """source.RingBuffer -> sink.RingBuffer: the smallest Lava graph, for the runner's own behaviour."""
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.io import sink, source

    src = source.RingBuffer(data=np.zeros((3, 5)) if data is None else data)
    out = sink.RingBuffer(shape=(src.s_out.shape[0],), buffer=min(steps, 10))
    src.s_out.connect(out.a_in)
    cfg = Loihi2SimCfg(
        select_tag="fixed_pt",
        exception_proc_model_map={
            source.RingBuffer: source.PySendModelFloat,
            sink.RingBuffer: sink.PyReceiveModelFloat,
        },
    )
    return src, out, cfg


def test_the_shim_refuses_another_lava_version(monkeypatch):
    real = importlib.metadata.version
    monkeypatch.setattr(importlib.metadata, "version", lambda d: "0.11.0" if d == "lava-nc" else real(d))

    class NeverCompiled:
        runtime = None

        def compile(self, run_cfg):
            raise AssertionError("compiled against an unchecked lava")

    with pytest.raises(UnsupportedVersion, match=r"lava-nc 0\.10\.0, found 0\.11\.0"):
        run_graph(NeverCompiled(), None, 1, lambda: None)


def test_exception_in_an_adapter_is_surfaced():
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.io import sink, source

    from neuroflyer.processes.quantize.process import Quantize

    obs = np.zeros((12, 6))
    obs[4, 3] = np.nan
    src = source.RingBuffer(data=obs)
    quantize = Quantize(
        codec=HostCodec(input_gain=1.0, output_scale=np.ones(6), output_bias=np.zeros(6)), shape=(12,)
    )
    out = sink.RingBuffer(shape=(12,), buffer=6)
    src.s_out.connect(quantize.inp)
    quantize.out.connect(out.a_in)
    models = {source.RingBuffer: source.PySendModelFloat, sink.RingBuffer: sink.PyReceiveModelFixed}
    cfg = Loihi2SimCfg(select_tag="fixed_pt", exception_proc_model_map=models)
    with pytest.raises(LavaRunError, match="non-finite observation at Lava step 4") as info:
        run_graph(src, cfg, 6, lambda: out.data.get())
    assert info.value.cause_type == "ValueError"
    assert live_children() == []


def test_only_the_runtime_s_own_processes_are_ended():
    src, out, cfg = ring_graph(5)
    bystander = mp.get_context("fork").Process(target=time.sleep, args=(30,), name="bystander")

    def read():  # stands for another thread starting a process of its own while the run is up
        bystander.start()
        return out.data.get()

    try:
        data, timing = run_graph(src, cfg, 5, read)
        assert data.shape == (3, 5) and timing["lava_steps"] == 5
        assert bystander.is_alive(), "the runner ended a process its runtime did not start"
        assert [c.pid for c in live_children()] == [bystander.pid]
    finally:
        bystander.kill()
        bystander.join()


@pytest.mark.parametrize("stage", ["_build_message_infrastructure", "_build_processes"])
def test_a_start_up_failure_names_its_cause_and_leaves_nothing(monkeypatch, stage):
    from lava.magma.runtime.runtime import Runtime

    def refuse(self):
        raise OSError(f"refused in {stage}")

    monkeypatch.setattr(Runtime, stage, refuse)
    shm_before = linked()
    src, out, cfg = ring_graph(5)
    with pytest.raises(LavaRunError, match=f"OSError: refused in {stage}") as info:
        run_graph(src, cfg, 5, out.data.get)
    assert info.value.cause_type == "OSError", "clean-up replaced the real cause"
    assert live_children() == []
    # By _build_processes the channels' shared memory exists; it must be unlinked.
    assert unowned(linked() - shm_before, ours={os.getpid()}) == set()


def _signal_when_forking(signum: int, sent: list) -> threading.Thread:
    """Send ``signum`` to this process as soon as Lava has forked its first process."""

    def watch():
        deadline = time.monotonic() + 60
        while not mp.active_children() and time.monotonic() < deadline:
            time.sleep(0.002)
        sent.append(len(mp.active_children()))
        os.kill(os.getpid(), signum)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_during_start_up_interrupts_the_run(signum):
    steps = 200_000  # far longer than the test allows, should the signal be dropped
    src, out, cfg = ring_graph(steps)
    sent: list = []
    start = time.perf_counter()
    watcher = _signal_when_forking(signum, sent)
    with pytest.raises(LavaInterrupted) as info, terminate_as_interrupt():
        run_graph(src, cfg, steps, lambda: out.data.get())
    watcher.join()
    assert sent, "the signal was never sent"
    if signum == signal.SIGTERM:
        assert isinstance(info.value, LavaTerminated) and isinstance(info.value, Terminated)
        assert info.value.signum == signal.SIGTERM and info.value.cause_type == "Terminated"
    assert time.perf_counter() - start < 30, "the run went on after the signal"
    assert live_children() == []


def test_ctrl_c_stops_the_run_and_keeps_the_flown_steps(tmp_path):
    script = tmp_path / "fly.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import dataclasses
            from neuroflyer.processes.closed_loop import fly_lava_episodes
            from neuroflyer.lava_runtime import LavaInterrupted
            from neuroflyer.envs import eval_env_config
            cfg = dataclasses.replace(eval_env_config("undock"), episode_length=100000)
            try:
                fly_lava_episodes("lava-cpu", {str(DEFAULT_NET)!r}, cfg, [0])
            except LavaInterrupted as exc:
                print("INTERRUPTED", len(exc.partial.actions), exc, flush=True)
            """
        )
    )
    proc = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    parent = psutil.Process(proc.pid)
    try:
        deadline = time.time() + 60
        while len(parent.children()) < 5 and time.time() < deadline:  # the model processes are forked
            time.sleep(0.2)
        time.sleep(1.0)  # let it fly some control steps
        forked = [
            c for c in parent.children(recursive=True) if "resource_tracker" not in " ".join(c.cmdline())
        ]
        assert len(forked) >= 5, "the Lava run did not start"
        os.kill(proc.pid, signal.SIGINT)
        output, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    line = next((ln for ln in output.splitlines() if ln.startswith("INTERRUPTED")), None)
    assert line is not None, output
    assert int(line.split()[1]) > 0, "no control step was kept"
    assert "interrupted" in line
    alive = [c for c in forked if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
    assert alive == [], f"left behind: {alive}"


FLY = ["fly", "--backend", "lava-cpu", "--task", "undock"]
VERIFY = ["verify", str(DEFAULT_NET), "--steps", "2000"]
BENCH = ["bench", "lava", "--steps", "50", "--repeats", "1"]
EVAL = ["eval", "--backends", "lava-cpu", "--seeds", "3"]
FLY_FORKS = 6
"""Processes the closed loop's runtime forks: its 4 model processes (environment, quantize, the SDNN in one
process, dequantize) and runtime service (lava's actors) and the shared-memory manager. All alive means the run
is up; fewer, that it is starting."""
VERIFY_FORKS = 11
"""The same for the netx graph ``verify`` runs first (10 actors and the manager)."""

SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGKILL]


def _check(result) -> None:
    assert result.left == [], f"left running: {result.left}\n{result.output}"
    assert result.shm_left == [], f"shared memory left: {result.shm_left}\n{result.output}"
    if result.signum != signal.SIGKILL:
        assert result.returncode == 128 + result.signum, result.output
    assert result.returncode != 0, "the signal did not stop the run"


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL], ids=["TERM", "KILL"])
def test_a_signalled_fly_mid_run_leaves_nothing(tmp_path, signum):
    result = probe(FLY, signum, tmp_path, children=FLY_FORKS, delay_s=0.3)
    assert result.forked_at_signal >= FLY_FORKS and result.shm_at_signal, "not mid-run"
    _check(result)


@pytest.mark.slow
@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: s.name)
@pytest.mark.parametrize("when", ["start-up", "mid-run"])
def test_a_signalled_fly_leaves_nothing(tmp_path, signum, when):
    children = 1 if when == "start-up" else FLY_FORKS
    result = probe(FLY, signum, tmp_path, children=children, delay_s=0.0 if when == "start-up" else 0.3)
    if when == "start-up":
        assert 1 <= result.forked_at_signal < FLY_FORKS, "not during start-up"
    _check(result)


@pytest.mark.slow
@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: s.name)
@pytest.mark.parametrize(
    ("args", "children", "delay_s"),
    [(VERIFY, VERIFY_FORKS, 0.3), (BENCH, FLY_FORKS, 0.05), (EVAL, FLY_FORKS, 0.3)],
    ids=["verify", "bench-lava", "eval"],
)
def test_a_signalled_lava_command_mid_run_leaves_nothing(tmp_path, signum, args, children, delay_s):
    if args[0] == "eval":
        args = [*args, "--out", str(tmp_path / "eval")]
    result = probe(args, signum, tmp_path, children=children, delay_s=delay_s)
    assert result.shm_at_signal, "the signal came before or after the Lava run"
    _check(result)
