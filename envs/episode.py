"""The episode contract: how an evaluation episode is flown, what it records, and how it is judged.

Every flight goes through :class:`EpisodeRecorder`, whoever computes the actions: the batched backends
(:func:`fly`, many robots at once), the Lava environment process (one robot, one ``step`` per control step of
K Lava steps) and the calibration recording of the SDNN export. They differ only in who computes the action.

One control step::

    record obs (the observation the action is computed from) and the action
    env.step(action)                       # decimation physics steps
    record the errors, the pose and the goal after the step; failed |= terminated
    a simulation that diverged raises SimulationDiverged, carrying the episodes flown so far

Each step's record is one row of ``STEP_DTYPE``, a numpy structured type: fields have names, never column
positions, so a record file written by one process reads back the same in another.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from neuroflyer.envs.astrobee_env import AstrobeeEnv, EnvError
from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.controller import Controller
from neuroflyer.envs.mdp.observations import OBS_DIM, orientation_error_body
from neuroflyer.envs.mdp.terminations import at_goal
from neuroflyer.envs.robot import ACTION_DIM
from neuroflyer.envs.seeds import check_seeds

STEP_DTYPE = np.dtype(
    [
        ("position_error_m", np.float64),
        ("orientation_error_deg", np.float64),
        ("position_error_xyz_m", np.float64, (3,)),
        ("orientation_error_xyz_deg", np.float64, (3,)),
        ("observation", np.float64, (OBS_DIM,)),
        ("action", np.float64, (ACTION_DIM,)),
        ("qpos", np.float64, (7,)),
        ("goal_pos", np.float64, (3,)),
        ("goal_quat", np.float64, (4,)),
        ("failed", np.bool_),
        ("diverged", np.bool_),
    ]
)
"""One control step of one episode. Errors and pose are those after the step; ``observation`` is what the
action was computed from. ``position_error_xyz_m`` is goal minus robot in the world frame,
``orientation_error_xyz_deg`` the body-frame rotation vector to the goal attitude in degrees."""


class SimulationDiverged(EnvError):
    """The simulated state blew up (NaN or inf). ``episodes`` holds every episode up to that step."""

    def __init__(self, message: str, episodes: list[Episode] | None = None):
        super().__init__(message)  # args stay (message,), so the error pickles out of a Lava model process
        self.episodes = episodes or []


@dataclass
class Episode:
    """One flown episode: its per-step record, and the metrics every report uses."""

    task: str
    """``undock`` or ``random``."""
    seed: int
    """Episode seed (fixes the goal and any randomised dynamics)."""
    steps: np.ndarray
    """(T,) ``STEP_DTYPE`` rows, one per control step flown."""
    control_dt: float = 0.1
    """Seconds of simulated time per control step."""
    episode_length: int = 0
    """Control steps a complete episode has; ``partial`` when fewer were flown (0: as many as were flown)."""
    timing: dict = field(default_factory=dict)
    """Wall-clock figures of the run that flew it (Lava backends: compile, start-up, ms per Lava step)."""
    counts: dict = field(default_factory=dict)
    """Activity of the network that flew it (SDNN backends: messages, synaptic operations, saturation)."""

    # ------------------------------------------------------------------ per-step views
    @property
    def position_error_m(self) -> np.ndarray:
        return self.steps["position_error_m"]

    @property
    def orientation_error_deg(self) -> np.ndarray:
        return self.steps["orientation_error_deg"]

    @property
    def observations(self) -> np.ndarray:
        return self.steps["observation"]

    @property
    def actions(self) -> np.ndarray:
        return self.steps["action"]

    @property
    def failed(self) -> bool:
        """The episode terminated early: it left the workspace or its simulation blew up."""
        return bool(self.steps["failed"].any())

    @property
    def diverged(self) -> bool:
        return bool(self.steps["diverged"].any())

    @property
    def partial(self) -> bool:
        """Fewer control steps than a complete episode has (the run stopped early)."""
        return len(self.steps) < self.episode_length

    # ------------------------------------------------------------------ metrics
    @property
    def final_position_m(self) -> float:
        return float(self.position_error_m[-1])

    @property
    def final_orientation_deg(self) -> float:
        return float(self.orientation_error_deg[-1])

    @property
    def rmse_position_m(self) -> float:
        return _rms(self.position_error_m)

    @property
    def rmse_orientation_deg(self) -> float:
        return _rms(self.orientation_error_deg)

    @property
    def final_position_m_axis_mean(self) -> float:
        """The paper's convention: |error| per axis, averaged over x, y and z."""
        return float(np.abs(self.steps["position_error_xyz_m"][-1]).mean())

    @property
    def final_orientation_deg_axis_mean(self) -> float:
        return float(np.abs(self.steps["orientation_error_xyz_deg"][-1]).mean())

    @property
    def rmse_position_m_axis_mean(self) -> float:
        """Per-axis RMSE over the episode, averaged over x, y and z."""
        return float(np.sqrt(np.mean(self.steps["position_error_xyz_m"] ** 2, axis=0)).mean())

    @property
    def rmse_orientation_deg_axis_mean(self) -> float:
        return float(np.sqrt(np.mean(self.steps["orientation_error_xyz_deg"] ** 2, axis=0)).mean())

    @property
    def success(self) -> bool:
        """Within 2 cm and 1 degree at the end, without a failure."""
        return bool(at_goal(self.final_position_m, self.final_orientation_deg)) and not self.failed

    @property
    def settling_time_s(self) -> float | None:
        """Simulated time from which the robot stays within 2 cm and 1 degree to the end; None if it never does."""
        return settling_time_s(self.position_error_m, self.orientation_error_deg, self.control_dt)

    def summary(self) -> dict:
        """The scalar metrics, for JSON records."""
        return {
            "task": self.task,
            "seed": self.seed,
            **{name: getattr(self, name) for name in SCALAR_METRICS},
            "success": self.success,
            "settling_time_s": self.settling_time_s,
            "failed": self.failed,
            "diverged": self.diverged,
            "partial": self.partial,
            "control_steps": len(self.steps),
        }


SCALAR_METRICS = (
    "final_position_m",
    "final_orientation_deg",
    "rmse_position_m",
    "rmse_orientation_deg",
    "final_position_m_axis_mean",
    "final_orientation_deg_axis_mean",
    "rmse_position_m_axis_mean",
    "rmse_orientation_deg_axis_mean",
)
"""The pose metrics of every episode, by attribute name."""


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def settling_time_s(position_m: np.ndarray, orientation_deg: np.ndarray, control_dt: float) -> float | None:
    """Time of the first control step from which every later step is within the success tolerance.

    Step i (0-based) ends at ``(i + 1) * control_dt``. None when the last step is outside the tolerance.
    """
    ok = at_goal(np.asarray(position_m), np.asarray(orientation_deg))
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    first_settled = 0 if len(bad) == 0 else int(bad[-1]) + 1
    return (first_settled + 1) * control_dt


def eval_env_config(task: str, base: EnvConfig | None = None, **overrides) -> EnvConfig:
    """Evaluation settings: no auto-reset (the final state is read), no randomisation, optional fixed scales.

    ``overrides`` are ``EnvConfig`` fields (``mass_scale``, ``episode_length``, ...); None values are skipped.
    """
    base = base or EnvConfig()
    return dataclasses.replace(
        base,
        task=dataclasses.replace(base.task, name=task),
        randomization=dataclasses.replace(base.randomization, enabled=False),
        auto_reset=False,
        **{k: v for k, v in overrides.items() if v is not None},
    )


class EpisodeRecorder:
    """N robots flying one evaluation episode each, recorded one control step at a time.

    Args:
        env_cfg: the episode's settings; ``auto_reset`` must be off (an episode's final state is read).
        seeds: one episode seed per robot.
        steps: control steps to record (default ``env_cfg.episode_length``).
    """

    def __init__(self, env_cfg: EnvConfig, seeds: Sequence[int], steps: int | None = None):
        if env_cfg.auto_reset:
            raise ValueError("an evaluation episode needs auto_reset=False (see eval_env_config)")
        self.cfg = env_cfg
        self.seeds = check_seeds(seeds)
        self.length = int(steps or env_cfg.episode_length)
        self.env = AstrobeeEnv(env_cfg, num_envs=len(self.seeds))
        self.obs = self.env.reset(seeds=self.seeds)
        """(N, OBS_DIM) the observation the next action is to be computed from."""
        self.record = np.zeros((self.length, len(self.seeds)), dtype=STEP_DTYPE)
        """(length, N) the per-step rows; the first ``t`` are filled."""
        self.t = 0
        """Control steps recorded so far."""

    @property
    def done(self) -> bool:
        return self.t >= self.length

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply ``action`` (N, ACTION_DIM) for one control step, record it, and return the next observation.

        Raises:
            SimulationDiverged: a robot's simulation blew up; the step is recorded first.
            EnvError: the action has the wrong shape or is not finite.
        """
        if self.done:
            raise EnvError(f"the episode is over: all {self.length} control steps are recorded")
        env, row = self.env, self.record[self.t]
        action = env.check_action(action)  # before the record takes it: one line, not numpy's broadcast error
        row["observation"], row["action"] = self.obs, action
        result = env.step(action)
        state = env.robot_state()
        row["position_error_m"] = result.info["position_error_m"]
        row["orientation_error_deg"] = np.degrees(result.info["orientation_error_rad"])
        row["position_error_xyz_m"] = state.goal_pos - state.pos
        row["orientation_error_xyz_deg"] = np.degrees(orientation_error_body(state))
        row["qpos"], row["goal_pos"], row["goal_quat"] = env.qpos, env.goal_pos, env.goal_quat
        previous = self.record[self.t - 1]["failed"] if self.t else False
        row["failed"] = previous | result.terminated
        row["diverged"] = result.info["diverged"]
        self.t += 1
        self.obs = result.obs
        if row["diverged"].any():
            robots = np.flatnonzero(row["diverged"])
            raise SimulationDiverged(
                f"the simulation diverged (non-finite state) at control step {self.t} of seed(s) "
                f"{[self.seeds[i] for i in robots[:10]]}; last action "
                f"{np.array2string(np.asarray(action)[robots[0]], precision=3)}",
                self.episodes(),
            )
        return self.obs

    def episodes(self) -> list[Episode]:
        """The episodes as recorded so far (partial ones before the end)."""
        return [
            Episode(
                self.cfg.task.name,
                seed,
                self.record[: self.t, i].copy(),
                control_dt=self.cfg.control_dt,
                episode_length=self.length,
            )
            for i, seed in enumerate(self.seeds)
        ]

    def close(self) -> None:
        self.env.close()


def fly(
    controller: Controller | Callable[[np.ndarray], np.ndarray],
    env_cfg: EnvConfig,
    seeds: Sequence[int],
    steps: int | None = None,
) -> list[Episode]:
    """Fly one episode per seed, all robots at once, and return them.

    Raises:
        SimulationDiverged: with ``episodes`` holding every robot's flight up to the divergence. Any other
            exception that stops the flight (Ctrl-C included) also carries ``episodes``.
    """
    recorder = EpisodeRecorder(env_cfg, seeds, steps)
    try:
        getattr(controller, "reset", lambda: None)()
        while not recorder.done:
            recorder.step(controller(recorder.obs))
        return _with_counts(recorder.episodes(), controller)
    except BaseException as exc:
        # Whatever stops the flight (Ctrl-C included) hands on what was flown, as SimulationDiverged does.
        if not getattr(exc, "episodes", None):
            exc.episodes = recorder.episodes()
            with contextlib.suppress(Exception):  # the counts are a bonus here; never mask the real error
                _with_counts(exc.episodes, controller)
        raise
    finally:
        recorder.close()


def _with_counts(episodes: list[Episode], controller) -> list[Episode]:
    per_robot = getattr(controller, "episode_counts", list)()
    for episode, counts in zip(episodes, per_robot, strict=False):
        episode.counts.update(counts)
    return episodes


def read_record(path: str, task: str, seed: int, control_dt: float) -> Episode | None:
    """The episode in a one-robot record file (``STEP_DTYPE`` rows, unflown rows zero), or None if unreadable.

    Used by the Lava closed loop: its environment process writes each control step there, and the file is
    what survives a run that fails.
    """
    try:
        rows = np.load(path)
    except (OSError, ValueError):
        return None
    flown = int(np.count_nonzero(np.linalg.norm(rows["goal_quat"], axis=1)))  # unflown rows are all zero
    return Episode(task, seed, rows[:flown].copy(), control_dt=control_dt, episode_length=len(rows))


def new_record_file(path: str, length: int) -> None:
    """A zeroed record file for one robot's episode of ``length`` control steps (see ``read_record``)."""
    record = np.lib.format.open_memmap(path, mode="w+", dtype=STEP_DTYPE, shape=(length,))
    record.flush()
    del record
