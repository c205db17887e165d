"""The batched Astrobee environment: N free-flying robots stepped together through ``mujoco.rollout``.

=============  =========================================================================================
action         (N, 6) in [-1, 1]: body-frame force (x, y, z) then torque, as fractions of the fan limits
observation    (N, 12) body frame: linear and angular velocity, position and orientation error (see mdp)
reward         weighted sum of ``mdp.rewards`` terms (RewardConfig)
start          at rest at the origin, identity attitude; goal from the task and the episode's seed
terminated     failure: farther than ``max_distance`` from the goal, or a non-finite simulated state
truncated      ``episode_length`` control steps elapsed (not a failure)
=============  =========================================================================================

One control step holds the action for ``decimation`` physics steps. Every robot has its own MjModel so that
randomised masses, inertias, thrusts and centres of mass coexist in one batched rollout.

Flight conditions (``EnvConfig``: action delay, actuator lag, sensor noise, centre-of-mass offset, initial
velocities) are drawn per robot at each reset (``neuroflyer.envs.conditions``). The delay and lag sit between
the action and the motors (``neuroflyer.envs.actuation``); the noise between the state and the observation.
With all of them at zero the environment computes exactly what it did before they existed.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
from mujoco import rollout

from neuroflyer.cpus import available_cpus
from neuroflyer.envs import conditions
from neuroflyer.envs.actuation import ActuatorLine
from neuroflyer.envs.conditions import Conditions, ObservationNoise
from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.mdp import observations, rewards, terminations
from neuroflyer.envs.mdp.state import RobotState
from neuroflyer.envs.randomization import Dynamics, apply_dynamics, movable_com, sample_dynamics
from neuroflyer.envs.robot import build_model
from neuroflyer.envs.tasks import sample_goal
from neuroflyer.errors import NeuroflyerError


class EnvError(NeuroflyerError, ValueError):
    """An action or state the environment refuses (wrong shape, NaN or inf)."""


@dataclass
class StepResult:
    """What ``AstrobeeEnv.step`` returns; arrays have a leading robot axis."""

    obs: np.ndarray
    """(N, 12) observation after the step (of the new episode where a robot was auto-reset)."""
    reward: np.ndarray
    """(N,) reward for the step."""
    terminated: np.ndarray
    """(N,) bool: the episode failed."""
    truncated: np.ndarray
    """(N,) bool: the episode ran out of time."""
    info: dict = field(default_factory=dict)
    """Per-step errors, reward terms, ``delayed_action`` (the command that acted, after the delay),
    ``actuator_output`` (the lag's output at the end of the step), and ``episode`` metrics of the robots whose
    episode just ended."""


class AstrobeeEnv:
    """N Astrobees, each flying its own episode toward its own goal."""

    def __init__(
        self, cfg: EnvConfig | None = None, num_envs: int = 1, seed: int = 0, nthread: int | None = None
    ):
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise EnvError(f"num_envs must be an integer >= 1, got {num_envs!r}")  # 0 crashed inside MuJoCo
        self.cfg = cfg or EnvConfig()
        self.num_envs = int(num_envs)
        self.rng = np.random.default_rng(seed)
        self.difficulty = 1.0
        """Scales random goals' ranges in (0, 1] for a training curriculum."""
        self.nominal = build_model(self.cfg.robot, movable_com=movable_com(self.cfg))
        self.body_id = mujoco.mj_name2id(self.nominal, mujoco.mjtObj.mjOBJ_BODY, "astrobee")
        self.models = [copy.deepcopy(self.nominal) for _ in range(num_envs)]
        nthread = nthread or min(available_cpus(), max(1, num_envs // 64))
        self._datas = [mujoco.MjData(self.nominal) for _ in range(nthread)]
        self._rollout = rollout.Rollout(nthread=nthread) if nthread > 1 else None
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        nstate = mujoco.mj_stateSize(self.nominal, self._spec)
        self._state = np.zeros((num_envs, nstate))
        self._state_out = np.zeros((num_envs, self.cfg.decimation, nstate))
        self._ctrl = np.zeros((num_envs, self.cfg.decimation, self.nominal.nu))
        self.goal_pos = np.zeros((num_envs, 3))
        self.goal_quat = np.tile([1.0, 0.0, 0.0, 0.0], (num_envs, 1))
        self.dynamics = [Dynamics()] * num_envs
        self.conditions = [Conditions()] * num_envs
        """Each robot's flight conditions for its current episode."""
        # Without a delay or a lag the action goes straight to the motors, as it always did.
        most = conditions.max_delay(self.cfg)
        self._actuators = (
            ActuatorLine(num_envs, self.nominal.nu, most, self.cfg.robot.physics_dt)
            if most > 0 or conditions.may_lag(self.cfg)
            else None
        )
        self._noise = ObservationNoise(num_envs, self.rng)
        self.step_count = np.zeros(num_envs, dtype=np.int64)
        self._prev_distance = np.zeros(num_envs)
        self._prev_angle = np.zeros(num_envs)
        self.reset()

    # ------------------------------------------------------------------ state access
    @property
    def qpos(self) -> np.ndarray:
        return self._state[:, 1:8]

    @property
    def qvel(self) -> np.ndarray:
        return self._state[:, 8:14]

    def robot_state(self) -> RobotState:
        return RobotState.from_qpos_qvel(self.qpos, self.qvel, self.goal_pos, self.goal_quat)

    def observe(self) -> np.ndarray:
        """The observation of the current step, sensor noise included (the same until the next step)."""
        return observations.observation(self._noise.perturb(self.robot_state()), self.cfg.observation)

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """(N,) distance to the goal in m and (N,) angle to the goal attitude in rad."""
        return _errors(self.robot_state())

    def _substate(self, env_ids: np.ndarray) -> RobotState:
        return RobotState.from_qpos_qvel(
            self.qpos[env_ids], self.qvel[env_ids], self.goal_pos[env_ids], self.goal_quat[env_ids]
        )

    # ------------------------------------------------------------------ episodes
    def reset(self, seeds: Sequence[int] | None = None) -> np.ndarray:
        """Start a new episode on every robot; ``seeds[i]`` fixes robot i's goal and dynamics."""
        self.reset_envs(np.arange(self.num_envs), seeds)
        return self.observe()

    def reset_envs(self, env_ids: np.ndarray, seeds: Sequence[int] | None = None) -> None:
        if seeds is not None and len(seeds) != len(env_ids):
            raise EnvError(f"got {len(seeds)} seeds for {len(env_ids)} robots")
        env_ids = np.asarray(env_ids)
        velocity = np.zeros((len(env_ids), 6))
        streams = []
        for k, i in enumerate(env_ids):
            rng = self.rng if seeds is None else np.random.default_rng(seeds[k])
            # Goal first, then dynamics, then conditions: a seed gives the same goal with any of them on or off.
            self.goal_pos[i], self.goal_quat[i] = sample_goal(self.cfg.task, rng, self.difficulty)
            dyn = sample_dynamics(self.cfg, rng)
            if dyn != self.dynamics[i]:
                apply_dynamics(self.models[i], self.nominal, dyn, self.body_id, self._datas[0])
                self.dynamics[i] = dyn
            self.conditions[i] = conditions.sample_conditions(self.cfg, rng)
            velocity[k] = conditions.initial_velocity(self.conditions[i], rng)
            streams.append(None if seeds is None else rng)
        self._state[env_ids] = 0.0
        self._state[env_ids, 4] = 1.0  # identity quaternion (qpos[3] is w)
        self._state[env_ids, 8:14] = velocity
        self.step_count[env_ids] = 0
        self._prev_distance[env_ids], self._prev_angle[env_ids] = _errors(self._substate(env_ids))
        conds = [self.conditions[i] for i in env_ids]
        if self._actuators is not None:
            self._actuators.reset(env_ids, [c.action_delay for c in conds], [c.actuator_tau for c in conds])
        self._noise.reset(env_ids, np.array([c.noise_std for c in conds]).reshape(-1, 4), streams)
        self._noise.draw(env_ids)

    # ------------------------------------------------------------------ dynamics
    def step(self, action: np.ndarray) -> StepResult:
        action = np.clip(self.check_action(action), -1.0, 1.0)
        blew_up = self._simulate(action)
        self.step_count += 1
        # Views into the state arrays: after an auto-reset below they already hold the new episodes' start.
        state = self.robot_state()
        distance, angle = _errors(state)
        blew_up |= terminations.non_finite(self.qpos, self.qvel)
        terms = rewards.reward_terms(
            self.cfg.reward,
            distance=distance,
            angle=angle,
            prev_distance=self._prev_distance,
            prev_angle=self._prev_angle,
            lin_vel=state.lin_vel,
            ang_vel=state.ang_vel,
            action=action,
        )
        reward = np.sum(list(terms.values()), axis=0)
        terminated = terminations.out_of_bounds(distance, self.cfg.max_distance) | blew_up
        truncated = terminations.time_out(self.step_count, self.cfg.episode_length) & ~terminated
        reward = np.where(blew_up, 0.0, reward)  # never hand a NaN reward to the learner
        self._prev_distance, self._prev_angle = distance, angle
        line = self._actuators
        info = {
            "position_error_m": distance,
            "orientation_error_rad": angle,
            "diverged": blew_up,
            "reward_terms": terms,
            "delayed_action": action if line is None else line.delayed.copy(),
            "actuator_output": action if line is None else line.output.copy(),
        }
        done = terminated | truncated
        reset = np.zeros(self.num_envs, dtype=bool)
        if done.any():
            ids = np.flatnonzero(done)
            info["episode"] = episode_metrics(distance[ids], angle[ids], ids, blew_up[ids])
            if self.cfg.auto_reset:
                self.reset_envs(ids)  # draws the new episodes' first noise
                reset[ids] = True
        self._noise.draw(np.flatnonzero(~reset))
        obs = observations.observation(self._noise.perturb(state), self.cfg.observation)
        if blew_up.any() and not self.cfg.auto_reset:
            obs[blew_up] = 0.0
        return StepResult(obs, reward, terminated, truncated, info)

    def check_action(self, action: np.ndarray) -> np.ndarray:
        """``action`` as a float64 (num_envs, nu) array (unclipped); ``EnvError`` unless it is one of finite
        real numbers (a complex action would lose its imaginary part, a string would not convert)."""
        try:
            array = np.asarray(action)
        except (TypeError, ValueError) as exc:  # ragged nested lists
            raise EnvError(f"action is not an array of numbers: {exc}") from None
        if array.dtype.kind not in "biuf":
            raise EnvError(f"action must be real numbers, got {array.dtype} values")
        expected = (self.num_envs, self.nominal.nu)
        if array.shape != expected:
            raise EnvError(f"action has shape {array.shape}, expected {expected}")
        array = array.astype(np.float64, copy=False)
        bad = ~np.isfinite(array).all(axis=1)
        if bad.any():
            raise EnvError(f"non-finite action for robot(s) {np.flatnonzero(bad)[:10].tolist()}")
        return array

    def _simulate(self, action: np.ndarray) -> np.ndarray:
        """Advance one control step; returns which robots' simulation diverged during it."""
        start_time = self._state[:, 0].copy()
        if self._actuators is None:
            self._ctrl[:] = action[:, None, :]
        else:
            self._actuators.controls(action, self._ctrl)
        kwargs = dict(skip_checks=True, nstep=self.cfg.decimation, state=self._state_out)
        if self._rollout is not None:
            self._rollout.rollout(self.models, self._datas, self._state, self._ctrl, **kwargs)
        else:
            rollout.rollout(self.models, self._datas, self._state, self._ctrl, **kwargs)
        self._state[:] = self._state_out[:, -1]
        # MuJoCo resets a diverging simulation to its initial state, so a clock that did not advance by the
        # full step is how a blow-up shows in the rollout's output.
        expected = start_time + self.cfg.decimation * self.nominal.opt.timestep
        return ~np.isclose(self._state[:, 0], expected, rtol=0.0, atol=1e-9)

    def close(self) -> None:
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None


def _errors(s: RobotState) -> tuple[np.ndarray, np.ndarray]:
    distance = np.linalg.norm(s.goal_pos - s.pos, axis=-1)
    angle = np.linalg.norm(observations.orientation_error_body(s), axis=-1)
    return distance, angle


def episode_metrics(distance, angle, env_ids, diverged) -> dict[str, np.ndarray]:
    """Final errors and success of finished episodes (success: within 2 cm and 1 degree at the end).

    ``diverged`` marks episodes whose simulation blew up; their last state is not a pose worth scoring.
    """
    angle_deg = np.degrees(angle)
    success = terminations.at_goal(distance, angle_deg) & ~diverged
    return {
        "env_ids": env_ids,
        "final_position_m": distance,
        "final_orientation_deg": angle_deg,
        "success": success,
        "diverged": diverged,
    }
