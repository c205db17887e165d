"""Faults in the Lava closed loop: the SDNN process's one-process model with a fault schedule, and a flight.

``PySdnnFaultModel`` is ``PySdnnModel`` (the whole network in one OS process, each Lava step one emulator step)
with the emulator swapped for ``neuroflyer.netx.emulator_faults.FaultyEmulator`` started on the schedule in the
process's ``proc_params["faults"]``, so the Lava graph and the emulator apply one ``faults.Schedule`` bit for bit.
It lives here, outside the process folder (Lava imports every module there), and is chosen with
``exception_proc_model_map`` (``sim_config(extra=...)``); the closed loop itself is unchanged.

The host's weight scrub runs in the model as the schedule's ``rewrite`` events (``faults.rewrite_events``, at the
first Lava step of every M-th control step: P + K c + 1). The state scrub and the output guard need the host
processes (quantize's pre-roll, the environment's clock) and fly on the emulator only.
"""

from __future__ import annotations

from pathlib import Path

from lava.magma.core.decorator import implements, requires, tag
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.netx import faults as F
from neuroflyer.processes.sdnn.models import PySdnnModel
from neuroflyer.processes.sdnn.process import Sdnn

FAULTS_PARAM = "faults"
"""The ``proc_params`` key of the schedule."""


@implements(proc=Sdnn, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PySdnnFaultModel(PySdnnModel):
    """``PySdnnModel`` applying ``proc_params["faults"]`` (a ``faults.Schedule``; absent: none)."""

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        from neuroflyer.netx.emulator_faults import FaultyEmulator

        old = self.emulator
        self.emulator = FaultyEmulator(old.net, sigma_delta=old.sigma_delta)
        self.emulator.start(proc_params.get(FAULTS_PARAM))


def set_faults(net: Sdnn, schedule: F.Schedule) -> None:
    """Give an ``Sdnn`` process the schedule ``PySdnnFaultModel`` applies (before the graph compiles)."""
    net.proc_params[FAULTS_PARAM] = schedule


def weight_scrub_schedule(schedule: F.Schedule, codec, every_control_steps: int) -> F.Schedule:
    """``schedule`` with the weight scrub's rewrites at the first Lava step of control steps M, 2M, ...."""
    if not every_control_steps:
        return schedule
    k, p = int(codec.clock.steps_per_control), int(codec.clock.preroll_steps)
    steps = [p + k * c + 1 for c in range(every_control_steps, schedule.num_steps, every_control_steps)]
    steps = [t for t in steps if t <= schedule.num_steps]
    return schedule.with_events(F.rewrite_events(steps))


def fly_faulty_lava_episode(net_path: str | Path | None, env_cfg, seed: int, schedule: F.Schedule):
    """One ``lava-cpu`` closed-loop episode (host input path, one-process SDNN) under ``schedule``; its
    ``timing`` is ``neuroflyer.lava_runtime.run_graph``'s (``ms_per_lava_step``, ...)."""
    from neuroflyer.envs.episode import new_record_file, read_record
    from neuroflyer.lava_runtime import run_graph
    from neuroflyer.netx.run_config import sim_config
    from neuroflyer.processes.closed_loop import build_graph, new_progress_file, read_progress
    from neuroflyer.tempdirs import run_tempdir

    with run_tempdir("neuroflyer-lava-") as tmp:
        record_path, progress_path = str(tmp / "record.npy"), str(tmp / "progress.npy")
        new_record_file(record_path, env_cfg.episode_length)
        new_progress_file(progress_path)
        graph = build_graph(net_path, env_cfg, seed, record_path=record_path, progress_path=progress_path)
        set_faults(graph.net, schedule)
        run_cfg = sim_config(extra={Sdnn: PySdnnFaultModel})
        _, timing = run_graph(
            graph.env, run_cfg, graph.num_steps, lambda: {}, progress=lambda: read_progress(progress_path)
        )
        episode = read_record(record_path, env_cfg.task.name, seed, env_cfg.control_dt)
        episode.timing = timing
        return episode
