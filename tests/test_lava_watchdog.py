"""The Lava runner's no-progress watchdog: a model that stops sending ends the run within the bound plus 5 s, with
one line naming the process left waiting, exit status 2, no process and no shared-memory segment left, and the
episodes finished before it kept."""

import json
import os
import subprocess
import sys
import textwrap
import time
import uuid

import numpy as np
import pytest
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol
from lava_probe import TAG, linked, live_children, neuroflyer_command, tagged, unowned

from neuroflyer.lava_runtime import LavaStalled, run_graph

BOUND_S = 2.0


class Relay(AbstractProcess):
    """Passes its input on for ``sends`` steps, then receives and sends nothing more."""

    def __init__(self, shape=(3,), sends=5):
        super().__init__(shape=shape, sends=sends)
        self.inp = InPort(shape=shape)
        self.out = OutPort(shape=shape)


@implements(proc=Relay, protocol=LoihiProtocol)
@requires(CPU)
class PyRelayModel(PyLoihiProcessModel):
    inp: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)

    def run_spk(self):
        x = self.inp.recv()
        if self.time_step <= self.proc_params["sends"]:
            self.out.send(x)


def test_a_model_that_stops_sending_is_named_and_the_run_ends():
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.io import sink, source

    shm_before = linked()
    src = source.RingBuffer(data=np.zeros((3, 4)))
    relay = Relay(sends=5)
    out = sink.RingBuffer(shape=(3,), buffer=10)
    src.s_out.connect(relay.inp)
    relay.out.connect(out.a_in)
    models = {
        source.RingBuffer: source.PySendModelFloat,
        sink.RingBuffer: sink.PyReceiveModelFloat,
        Relay: PyRelayModel,
    }
    cfg = Loihi2SimCfg(select_tag="fixed_pt", exception_proc_model_map=models)
    start = time.monotonic()
    with pytest.raises(LavaStalled) as info:
        run_graph(src, cfg, 100_000, out.data.get, stall_s=BOUND_S)
    assert time.monotonic() - start < BOUND_S + 5 + 5, "the watchdog did not end the run"  # + start-up
    message = str(info.value)
    assert "\n" not in message and f"no Lava step completed in {BOUND_S:g} s" in message, message
    # The sink waits in recv for the step the relay never sent; nothing else is inside a step.
    assert "PyReceiveModelFloat) in run_spk (" in message and "), in recv" in message, message
    assert "PyRelayModel" not in message and "PySendModelFloat" not in message, message
    assert live_children() == []
    assert unowned(linked() - shm_before, ours={os.getpid()}) == set()


STALLING_EVAL = """
import dataclasses, sys, time
import neuroflyer.envs as envs
from neuroflyer.processes import closed_loop
from neuroflyer.processes.dequantize.models import PyDequantizeModel
from neuroflyer.processes.dequantize.process import Dequantize

STALL_AT, STAMP = int(sys.argv[1]), sys.argv[2]


class StopsSending(PyDequantizeModel):
    def run_spk(self):
        if self.time_step < STALL_AT:
            return super().run_spk()
        self.inp.recv()
        if self.time_step == STALL_AT:
            open(STAMP, "w").write(repr(time.time()))
        # sends no action: the environment waits for this step's forever


built = []
real_sim_config = closed_loop.sim_config


def sim_config(sigma_delta="chip", extra=None):
    built.append(1)
    stall = {Dequantize: StopsSending} if len(built) == 2 else {}  # the second episode stalls
    return real_sim_config(sigma_delta, {**(extra or {}), **stall})


closed_loop.sim_config = sim_config
real_env = envs.eval_env_config
envs.eval_env_config = lambda task, **kw: dataclasses.replace(real_env(task, **kw), episode_length=6)
from neuroflyer.apps.cli import main

sys.exit(main(sys.argv[3:]))
"""


@pytest.mark.slow  # a real neuroflyer eval in a subprocess: about 30 s on a loaded machine
def test_a_stalled_eval_exits_2_leaves_nothing_and_keeps_the_finished_episode(tmp_path):
    script, stamp, out = tmp_path / "stalling_eval.py", tmp_path / "stalled_at", tmp_path / "eval"
    script.write_text(textwrap.dedent(STALLING_EVAL))
    tag = uuid.uuid4().hex
    shm_before = linked()
    args = ["eval", "--backends", "lava-cpu", "--tasks", "undock", "--seeds", "2", "--out", str(out)]
    args += ["--no-figures", "--no-progress", "--stall-timeout", str(BOUND_S)]
    proc = subprocess.Popen(
        [sys.executable, str(script), "10", str(stamp), *args],
        env={**os.environ, TAG: tag},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = []  # (time read, line): the error line is printed once the run has ended and been cleaned up
    try:
        for line in proc.stderr:
            lines.append((time.time(), line.rstrip("\n")))
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    output = "\n".join(line for _, line in lines)
    assert proc.returncode == 2, output
    assert stamp.is_file(), "the model never stopped sending"
    errors = [(t, line) for t, line in lines if line.startswith("neuroflyer eval:")]
    assert len(errors) == 1, output
    (ended, error), stalled = errors[0], float(stamp.read_text())
    assert ended - stalled < BOUND_S + 5, f"the run ended {ended - stalled:.1f} s after the stall"
    assert "seed 1: stopped after" in error and f"no Lava step completed in {BOUND_S:g} s" in error, error
    assert "PyMujocoEnvModel) in run_spk (models.py:" in error and "), in recv" in error, error
    deadline = time.monotonic() + 10
    while (tagged(tag) or unowned(linked() - shm_before)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert tagged(tag) == [], "processes left"
    assert unowned(linked() - shm_before) == set(), "shared memory left"
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    complete = [r["seed"] for r in records if r["complete"]]
    assert complete == [
        0
    ], f"the finished episode was not kept: {[(r['seed'], r['complete']) for r in records]}"
    assert neuroflyer_command()  # the probe's helpers are the ones the signal tests use
