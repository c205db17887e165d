"""The Astrobee simulation as a Lava process: actions in, observations out, one episode recorded to a file."""

from __future__ import annotations

import dataclasses

import numpy as np
from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var

from neuroflyer.envs import ACTION_DIM, OBS_DIM, EnvConfig
from neuroflyer.netx.host import ControlClock


class MujocoEnv(AbstractProcess):
    """One Astrobee flying one seeded episode, stepped by the SDNN's actions.

    The model flies the episode through ``neuroflyer.envs.EpisodeRecorder(env_cfg, [seed])``, the episode
    contract every backend uses, over the very environment class PPO trained on.

    Timing, with the control clock's K and P (``neuroflyer.netx.host.ControlClock``) and the Lava time step
    t = 1, 2, ...::

        obs_out.send(obs)                          # the held observation, every step
        y = act_in.recv()                          # the dequantized network output of this same step
        if clock.is_readout(t) and control_step < episode_length:   # t > P and (t - P) % K == 0
            obs = recorder.step(y)                 # records obs and y, steps MuJoCo; sent from step t + 1 on
            record_file[control_step] = the step's row (errors, pose, goal, action, observation, flags)
            control_step += 1
        progress_file[0] = t                       # the Lava step completed (the runner's watchdog reads it)

    Outputs of the other K - 1 steps are received and dropped. The network's state is never reset, so the
    held observation lets the SDNN's three Dense delays settle (K >= 4 reaches the steady state of a constant
    input); K = 1 is the pipelined mode, in which every action comes from an observation three steps old.

    The episode goes on after a termination (leaving the workspace) exactly as the batched evaluation does,
    with ``failed`` set; once ``episode_length`` control steps are done the process holds its last observation
    and ignores actions. A simulation that diverges raises ``SimulationDiverged`` in the model, which stops
    the run; the rows written before it stay in the record file.

    Parameters
    ----------
    seed : int
        Episode seed: fixes the goal (and the dynamics, where randomisation is on).
    clock : ControlClock, optional
        K Lava steps per control step after P pre-roll steps, in which the robot waits at rest (the netx
        file's: ``HostCodec.clock``); default ``ControlClock()``, K = 4 without a pre-roll.
    env_cfg : EnvConfig, optional
        Environment settings (default ``EnvConfig()``). ``auto_reset`` is always turned off: the process
        records a single episode and reads its final state.
    task, episode_length, mass_scale, inertia_scale, thrust_scale : optional
        Override the fields of ``env_cfg`` of the same names (``task`` sets ``env_cfg.task.name``).
    record_path : str, optional
        A ``.npy`` file of ``episode_length`` ``STEP_DTYPE`` rows made with
        ``neuroflyer.envs.episode.new_record_file``, into which the model writes each control step's row. It
        is how the episode leaves the process (``neuroflyer.envs.episode.read_record``): Vars die with the
        runtime, the file also survives a run that fails.
    progress_path : str, optional
        A ``.npy`` file of one int64 (``neuroflyer.processes.closed_loop.new_progress_file``) into which the
        model writes each Lava step it completed: the run's progress, readable while it goes on
        (``neuroflyer.lava_runtime.run_graph``'s watchdog).
    """

    def __init__(
        self,
        *,
        seed: int,
        clock: ControlClock | None = None,
        env_cfg: EnvConfig | None = None,
        task: str | None = None,
        episode_length: int | None = None,
        mass_scale: float | None = None,
        inertia_scale: float | None = None,
        thrust_scale: float | None = None,
        record_path: str | None = None,
        progress_path: str | None = None,
        name: str | None = None,
    ) -> None:
        cfg = env_cfg or EnvConfig()
        if task is not None and task != cfg.task.name:
            cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, name=task))
        overrides = dict(
            episode_length=episode_length,
            mass_scale=mass_scale,
            inertia_scale=inertia_scale,
            thrust_scale=thrust_scale,
        )
        cfg = dataclasses.replace(
            cfg, auto_reset=False, **{k: v for k, v in overrides.items() if v is not None}
        )
        super().__init__(
            seed=int(seed),
            clock=ControlClock() if clock is None else clock,
            env_cfg=cfg,
            record_path=None if record_path is None else str(record_path),
            progress_path=None if progress_path is None else str(progress_path),
            name=name,
        )
        # Checked after AbstractProcess.__init__: Lava's __del__ needs its attributes even for a refused process.
        if not isinstance(self.proc_params["clock"], ControlClock):
            raise ValueError(f"clock must be a ControlClock, got {clock!r}")
        if cfg.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {cfg.episode_length}")
        self.act_in = InPort(shape=(ACTION_DIM,))
        self.obs_out = OutPort(shape=(OBS_DIM,))

        self.obs = Var(shape=(OBS_DIM,), init=0.0)
        """The observation being sent (held for K steps)."""
        self.qpos = Var(shape=(7,), init=np.array([0, 0, 0, 1, 0, 0, 0], dtype=float))
        """Pose: position (m) and attitude quaternion (w, x, y, z)."""
        self.goal_pos = Var(shape=(3,), init=0.0)
        self.goal_quat = Var(shape=(4,), init=np.array([1, 0, 0, 0], dtype=float))
        self.control_step = Var(shape=(1,), init=0)
        """Control steps applied so far."""
        self.lava_step = Var(shape=(1,), init=0)
        """Lava time steps run so far."""
        self.done = Var(shape=(1,), init=0)
        """1 once all ``episode_length`` control steps are applied."""
        self.failed = Var(shape=(1,), init=0)
        """1 once the episode terminated (the robot left the workspace)."""

    @property
    def env_cfg(self) -> EnvConfig:
        return self.proc_params["env_cfg"]

    @property
    def clock(self) -> ControlClock:
        return self.proc_params["clock"]
