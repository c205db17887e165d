"""CPU model of the environment process: the project's AstrobeeEnv stepped inside a Lava process."""

from __future__ import annotations

import numpy as np
from lava.magma.core.decorator import implements, requires
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol

from neuroflyer.envs.astrobee_env import AstrobeeEnv, EnvError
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
    position_error_m: np.ndarray = LavaPyType(np.ndarray, float)
    orientation_error_rad: np.ndarray = LavaPyType(np.ndarray, float)
    actions: np.ndarray = LavaPyType(np.ndarray, float)
    observations: np.ndarray = LavaPyType(np.ndarray, float)
    control_step: np.ndarray = LavaPyType(np.ndarray, int)
    lava_step: np.ndarray = LavaPyType(np.ndarray, int)
    done: np.ndarray = LavaPyType(np.ndarray, int)
    failed: np.ndarray = LavaPyType(np.ndarray, int)

    def __init__(self, proc_params) -> None:
        super().__init__(proc_params)
        # Built here, in the forked model process: MuJoCo objects never cross a process boundary.
        self.cfg = proc_params["env_cfg"]
        self.seed = proc_params["seed"]
        self.k = proc_params["steps_per_control"]
        self.env = AstrobeeEnv(self.cfg, num_envs=1)
        self._obs = self.env.reset(seeds=[self.seed])[0]
        path = proc_params["record_path"]
        self.record = None if path is None else np.load(path, mmap_mode="r+")

    def run_spk(self) -> None:
        self.obs_out.send(self._obs)
        action = self.act_in.recv()
        if self.time_step == 1:
            # Vars are assigned after __init__, so the reset's pose and goal are published here.
            self._publish()
        self.lava_step[0] = self.time_step
        if self.time_step % self.k or self.done[0]:
            return
        n = int(self.control_step[0])
        self.observations[n] = self._obs
        self.actions[n] = action
        result = self.env.step(action[None, :])
        distance = result.info["position_error_m"][0]
        angle = result.info["orientation_error_rad"][0]
        self.position_error_m[n], self.orientation_error_rad[n] = distance, angle
        self.failed[0] |= int(result.terminated[0])
        self.control_step[0] = n + 1
        self.done[0] = int(n + 1 >= self.cfg.episode_length)
        self._obs = result.obs[0]
        self._publish()
        if self.record is not None:
            self.record[n] = np.concatenate([[distance, angle], action, self.observations[n], self.failed])
        episode = result.info.get("episode")
        if episode is not None and episode["diverged"].any():
            raise EnvError(
                f"the simulation diverged (non-finite state) at control step {n + 1} of seed {self.seed} "
                f"(Lava step {self.time_step}); last action {np.array2string(action, precision=3)}"
            )

    def _publish(self) -> None:
        self.obs[:] = self._obs
        self.qpos[:] = self.env.qpos[0]
        self.goal_pos[:] = self.env.goal_pos[0]
        self.goal_quat[:] = self.env.goal_quat[0]
