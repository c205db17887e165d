"""CPU model of the Gymnasium environment process: the env built and stepped inside the model's OS process."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.envs.gym_env import clip_action
from neuroflyer.processes.gym_env.process import GymEnv


@implements(proc=GymEnv, protocol=LoihiProtocol)
@requires(CPU)
class PyGymEnvModel(PyLoihiProcessModel):
    """Untagged, so ``Loihi2SimCfg(select_tag='fixed_pt')`` picks it beside netx's fixed-point blocks."""

    act_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    obs_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    obs: np.ndarray = LavaPyType(np.ndarray, float)
    control_step: np.ndarray = LavaPyType(np.ndarray, int)
    lava_step: np.ndarray = LavaPyType(np.ndarray, int)
    ret: np.ndarray = LavaPyType(np.ndarray, float)
    done: np.ndarray = LavaPyType(np.ndarray, int)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        import gymnasium

        # Built here, in the forked model process: MuJoCo objects never cross a process boundary.
        self.env = gymnasium.make(proc_params["env_id"], **proc_params["env_kwargs"])
        self.current = np.asarray(self.env.reset(seed=proc_params["seed"])[0], dtype=np.float64)
        self.clock = proc_params["clock"]
        self.length = proc_params["episode_length"]
        self.t, self.ended, self.total = 0, False, 0.0
        path = proc_params["record_path"]
        self.record = None if path is None else np.load(path, mmap_mode="r+")
        path = proc_params["progress_path"]
        self.progress = None if path is None else np.load(path, mmap_mode="r+")

    def run_spk(self) -> None:
        self.obs_out.send(self.current)
        action = self.act_in.recv()
        self.lava_step[0] = self.time_step
        if self.time_step == 1:
            self.obs[:] = self.current  # Vars are assigned after __init__
        if self.progress is not None:
            self.progress[0] = self.time_step
        if not self.clock.is_readout(self.time_step) or self.ended or self.t >= self.length:
            return
        before = self.current
        obs, reward, terminated, truncated, _ = self.env.step(clip_action(self.env, action))
        if self.record is not None:
            row = self.record[self.t]
            row["observation"], row["action"], row["reward"] = before, action, reward
            row["terminated"], row["truncated"], row["flown"] = terminated, truncated, True
        self.current = np.asarray(obs, dtype=np.float64)
        self.t += 1
        self.total += float(reward)
        self.ended = bool(terminated or truncated)
        self.obs[:] = self.current
        self.control_step[0] = self.t
        self.ret[0] = self.total
        self.done[0] = int(self.ended or self.t >= self.length)
