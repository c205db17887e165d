"""CPU model of the environment process: the episode contract's recorder stepped inside a Lava process."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.envs.episode import EpisodeRecorder
from neuroflyer.processes.mujoco_env.process import MujocoEnv


@implements(proc=MujocoEnv, protocol=LoihiProtocol)
@requires(CPU)
class PyMujocoEnvModel(PyLoihiProcessModel):
    """Untagged, so ``Loihi2SimCfg(select_tag='fixed_pt')`` picks it beside netx's fixed-point blocks."""

    act_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    obs_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    obs: np.ndarray = LavaPyType(np.ndarray, float)
    qpos: np.ndarray = LavaPyType(np.ndarray, float)
    goal_pos: np.ndarray = LavaPyType(np.ndarray, float)
    goal_quat: np.ndarray = LavaPyType(np.ndarray, float)
    control_step: np.ndarray = LavaPyType(np.ndarray, int)
    lava_step: np.ndarray = LavaPyType(np.ndarray, int)
    done: np.ndarray = LavaPyType(np.ndarray, int)
    failed: np.ndarray = LavaPyType(np.ndarray, int)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        # Built here, in the forked model process: MuJoCo objects never cross a process boundary.
        self.clock = proc_params["clock"]
        self.recorder = EpisodeRecorder(proc_params["env_cfg"], [proc_params["seed"]])
        path = proc_params["record_path"]
        self.record = None if path is None else np.load(path, mmap_mode="r+")
        path = proc_params.get("progress_path")
        self.progress = None if path is None else np.load(path, mmap_mode="r+")

    def run_spk(self) -> None:
        self.obs_out.send(self.recorder.obs[0])
        action = self.act_in.recv()
        if self.time_step == 1:
            # Vars are assigned after __init__, so the reset's pose and goal are published here.
            self._publish()
        self.lava_step[0] = self.time_step
        if self.progress is not None:
            self.progress[0] = self.time_step
        if not self.clock.is_readout(self.time_step) or self.recorder.done:
            return
        n = self.recorder.t
        try:
            self.recorder.step(action[None, :])
        finally:
            # Written before a divergence propagates: the file is what outlives a failed run.
            if self.record is not None and self.recorder.t > n:
                self.record[n] = self.recorder.record[n, 0]
            self._publish()

    def _publish(self) -> None:
        rec = self.recorder
        self.obs[:] = rec.obs[0]
        self.qpos[:] = rec.env.qpos[0]
        self.goal_pos[:] = rec.env.goal_pos[0]
        self.goal_quat[:] = rec.env.goal_quat[0]
        self.control_step[0] = rec.t
        self.done[0] = int(rec.done)
        self.failed[0] = int(rec.t > 0 and rec.record[rec.t - 1, 0]["failed"])
