"""A Gymnasium environment as a Lava process: actions in, observations out, one episode recorded to a file."""

from __future__ import annotations

from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var

from neuroflyer.netx.host import ControlClock


class GymEnv(AbstractProcess):
    """One seeded episode of a Gymnasium task, stepped by the SDNN's actions.

    The model builds ``gymnasium.make(env_id, **env_kwargs)`` in its ``__init__`` (in the model's own OS
    process) and resets it with ``seed``. Timing, with the control clock's K and P
    (``neuroflyer.netx.host.ControlClock``) and the Lava time step t = 1, 2, ... (as
    ``neuroflyer.processes.mujoco_env.process.MujocoEnv``'s)::

        obs_out.send(obs)                          # the held observation, every step
        y = act_in.recv()                          # the dequantized network output of this same step
        if clock.is_readout(t) and not ended and control_step < episode_length:   # t > P and (t - P) % K == 0
            obs, r, terminated, truncated = env.step(clip(y, action_space))    # sent from step t + 1 on
            record_file[control_step] = (obs before the step, y, r, terminated, truncated, flown=True)
            control_step += 1; ret += r; ended = terminated or truncated
        progress_file[0] = t                       # the Lava step completed (the runner's watchdog reads it)

    Outputs of the other K - 1 steps are received and dropped; the network's state is never reset. Once the
    episode has ended, or ``episode_length`` control steps are done, the process holds its last observation
    and ignores actions. The record rows are ``neuroflyer.envs.gym_env.gym_step_dtype``'s, the batched
    flight's (``fly_gym``), so an episode flown here reads back as the same ``GymEpisode``.

    Parameters
    ----------
    env_id : str
        The Gymnasium id (``Hopper-v4``).
    seed : int
        ``env.reset(seed=...)``'s seed.
    obs_dim, action_dim : int
        The task's observation and action sizes (the ports' shapes).
    episode_length : int
        Control steps at most.
    clock : ControlClock, optional
        K Lava steps per control step after P pre-roll steps (the netx file's: ``HostCodec.clock``); default
        ``ControlClock()``, K = 4 without a pre-roll.
    env_kwargs : dict, optional
        Keyword arguments of ``gymnasium.make`` (plain values).
    record_path : str, optional
        A ``.npy`` file of ``episode_length`` rows (``neuroflyer.envs.gym_env.new_gym_record``) into which the
        model writes each control step's row: how the episode leaves the process, also from a failed run.
    progress_path : str, optional
        A ``.npy`` file of one int64 into which the model writes each Lava step it completed.
    """

    def __init__(
        self,
        *,
        env_id: str,
        seed: int,
        obs_dim: int,
        action_dim: int,
        episode_length: int,
        clock: ControlClock | None = None,
        env_kwargs: dict | None = None,
        record_path: str | None = None,
        progress_path: str | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(
            env_id=str(env_id),
            seed=int(seed),
            obs_dim=int(obs_dim),
            action_dim=int(action_dim),
            episode_length=int(episode_length),
            clock=ControlClock() if clock is None else clock,
            env_kwargs=dict(env_kwargs or {}),
            record_path=None if record_path is None else str(record_path),
            progress_path=None if progress_path is None else str(progress_path),
            name=name,
        )
        # Checked after AbstractProcess.__init__: Lava's __del__ needs its attributes even for a refused process.
        if not isinstance(self.proc_params["clock"], ControlClock):
            raise ValueError(f"clock must be a ControlClock, got {clock!r}")
        if int(episode_length) < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        self.act_in = InPort(shape=(int(action_dim),))
        self.obs_out = OutPort(shape=(int(obs_dim),))

        self.obs = Var(shape=(int(obs_dim),), init=0.0)
        """The observation being sent (held for K steps)."""
        self.control_step = Var(shape=(1,), init=0)
        """Control steps applied so far."""
        self.lava_step = Var(shape=(1,), init=0)
        """Lava time steps run so far."""
        self.ret = Var(shape=(1,), init=0.0)
        """The episode's return so far."""
        self.done = Var(shape=(1,), init=0)
        """1 once the episode ended (terminated or truncated) or all ``episode_length`` steps are applied."""

    @property
    def clock(self) -> ControlClock:
        return self.proc_params["clock"]

    @property
    def episode_length(self) -> int:
        return self.proc_params["episode_length"]
