"""Configuration of the environment: timing, task, observation scales, reward weights, flight conditions
(latency, sensor noise, actuator lag, mass properties, initial motion) and domain randomisation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from neuroflyer.envs.robot import HALF_SIZE_M, RobotConfig
from neuroflyer.errors import ConfigError

TASKS = ("undock", "random")
MAX_EPISODE_LENGTH = 100_000
"""Control steps of the longest episode (2.8 h at 10 Hz): a record of 32 MB per robot, hours of ``lava-cpu``.
Checked before anything is allocated for it."""


@dataclass(frozen=True)
class TaskConfig:
    """Which goals the robot is asked to reach. Every episode starts at rest at the origin, identity attitude."""

    name: str = "random"
    """``undock`` (0.5 m along +X, attitude held) or ``random`` (uniform goals, below)."""
    position_range: float = 0.5
    """Random goals: each position coordinate is uniform in +-this, in m."""
    rotation_range: float = 0.5
    """Random goals: quaternion normalize(1, U(+-this)^3); 0.5 gives up to about 60 degrees per axis."""
    undock_distance: float = 0.5
    """Undock: distance along +X, in m."""

    def __post_init__(self):
        if self.name not in TASKS:
            raise ValueError(f"unknown task {self.name!r}; choose one of {', '.join(TASKS)}")


@dataclass(frozen=True)
class ObservationConfig:
    """Fixed per-group scales: the observation is the physical quantity divided by its scale.

    Chosen so that typical values over a maneuver fill about +-1 to +-4: speeds stay under 0.2 m/s and rates
    under 0.5 rad/s, goals are at most 0.87 m and 82 degrees away. The SDNN sees the same numbers, so the
    scales also set its input resolution (one LSB of the input layer is scale/64 before any input gain).
    """

    lin_vel: float = 0.1
    """Body-frame linear velocity scale, m/s."""
    ang_vel: float = 0.2
    """Body-frame angular velocity scale, rad/s."""
    position_error: float = 0.25
    """Body-frame position error (goal minus robot) scale, m."""
    orientation_error: float = 0.5
    """Body-frame rotation-vector error scale, rad."""

    def vector(self) -> np.ndarray:
        """(12,) scale of each observation entry, in observation order."""
        return np.repeat([self.lin_vel, self.ang_vel, self.position_error, self.orientation_error], 3)


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms in ``neuroflyer.envs.mdp.rewards``; the per-step reward is their weighted sum.

    Two tanh kernels per error (coarse and fine) give a gradient both far from and close to the goal; the
    progress terms pay for closing the distance; the penalties keep the approach slow and the arrival at rest.
    """

    scale: float = 0.1
    """Multiplies the whole sum (keeps returns of order 10 for the critic)."""
    position_coarse: float = 1.0
    """Weight of 1 - tanh(d / position_coarse_std)."""
    position_coarse_std: float = 0.2
    """Length scale of the coarse position kernel, m."""
    position_fine: float = 1.0
    """Weight of 1 - tanh(d / position_fine_std)."""
    position_fine_std: float = 0.02
    """Length scale of the fine position kernel, m."""
    orientation_coarse: float = 1.0
    """Weight of 1 - tanh(theta / orientation_coarse_std)."""
    orientation_coarse_std: float = 0.3
    """Angle scale of the coarse orientation kernel, rad."""
    orientation_fine: float = 1.0
    """Weight of 1 - tanh(theta / orientation_fine_std)."""
    orientation_fine_std: float = 0.03
    """Angle scale of the fine orientation kernel, rad."""
    position_progress: float = 10.0
    """Weight of the decrease in distance over the step, per m."""
    orientation_progress: float = 2.0
    """Weight of the decrease in angle over the step, per rad."""
    lin_vel: float = -0.05
    """Weight of sum((v / 0.1 m/s)^2)."""
    ang_vel: float = -0.05
    """Weight of sum((omega / 0.2 rad/s)^2)."""
    action: float = -0.02
    """Weight of sum(action^2)."""


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomisation, drawn per robot at every reset. Off by default; training turns it on.

    The scales multiply the fixed ``EnvConfig`` scales; every other draw is added to its fixed condition. The
    condition ranges default to zero, which draws nothing: a configuration that leaves them alone flies exactly
    as it did before they existed (``neuroflyer.train.config`` sets the ranges training uses).
    """

    enabled: bool = False
    """Draw new dynamics at each reset."""
    mass_range: tuple[float, float] = (0.8, 1.2)
    """Mass is multiplied by U(low, high)."""
    inertia_range: tuple[float, float] = (0.8, 1.2)
    """Each principal moment is multiplied by its own U(low, high)."""
    thrust_range: tuple[float, float] = (0.8, 1.25)
    """Force and torque limits are multiplied by U(low, high) (Astrobee's GNC sim allows 25 % thrust error)."""
    action_delay_range: tuple[int, int] = (0, 0)
    """Control steps of action delay, a whole number uniform in [low, high] (both included)."""
    actuator_tau_range: tuple[float, float] = (0.0, 0.0)
    """Actuator time constant U(low, high), s."""
    obs_noise_position_range: tuple[float, float] = (0.0, 0.0)
    """Standard deviation of the position noise U(low, high), m (velocity noise follows; see EnvConfig)."""
    obs_noise_attitude_deg_range: tuple[float, float] = (0.0, 0.0)
    """Standard deviation of the attitude noise U(low, high), degrees (rate noise follows)."""
    com_offset: float = 0.0
    """Each centre-of-mass coordinate is shifted by U(+-this), m."""
    init_lin_vel: float = 0.0
    """Added to ``EnvConfig.init_lin_vel``: the bound of the uniform initial velocity per axis, m/s."""
    init_ang_vel: float = 0.0
    """Added to ``EnvConfig.init_ang_vel``: the bound of the uniform initial rate per axis, rad/s."""

    def __post_init__(self):
        for name in ("mass_range", "inertia_range", "thrust_range"):
            low, high = _pair(self, name)
            if not 0.0 < low <= high:
                raise ConfigError(f"randomization.{name} must be 0 < low <= high, got {getattr(self, name)}")
        for name in ("action_delay_range", "actuator_tau_range", "obs_noise_position_range"):
            _nonnegative_range(self, name)
        _nonnegative_range(self, "obs_noise_attitude_deg_range")
        low, high = self.action_delay_range
        if int(low) != low or int(high) != high:
            raise ConfigError(
                f"randomization.action_delay_range must be whole numbers, got {self.action_delay_range}"
            )
        for name in ("com_offset", "init_lin_vel", "init_ang_vel"):
            _nonnegative(self, name, "randomization.")


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an episode."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    """Physical parameters."""
    task: TaskConfig = field(default_factory=TaskConfig)
    """Goal distribution."""
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    """Observation scales."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """Domain randomisation."""
    decimation: int = 5
    """Physics steps per control step: 5 x 0.02 s gives 10 Hz control."""
    episode_length: int = 200
    """Control steps per episode (20 s; a 0.5 m move at Astrobee's thrust needs about 5 s)."""
    max_distance: float = 2.0
    """An episode terminates (a failure) when the robot is farther than this from its goal, m."""
    auto_reset: bool = True
    """Reset finished robots inside ``step`` (training); evaluation turns it off to read final states."""
    mass_scale: float = 1.0
    """Fixed multiplier on the mass, for robustness evaluation (applied on top of any randomisation)."""
    inertia_scale: float = 1.0
    """Fixed multiplier on all principal moments, for robustness evaluation."""
    thrust_scale: float = 1.0
    """Fixed multiplier on the force and torque limits, for robustness evaluation."""
    action_delay: int = 0
    """Control steps between the observation an action is computed from and the step it acts in. Until the
    first action arrives the fans are commanded zero. 0 is the ideal, instantaneous loop."""
    obs_noise_position: float = 0.0
    """Standard deviation of Gaussian noise on each world coordinate of the position the observation is computed
    from, m. The noise is drawn afresh every control step; rewards, terminations and scores use the true state."""
    obs_noise_attitude_deg: float = 0.0
    """Standard deviation of Gaussian noise on each axis of a small body-frame rotation applied to the attitude the
    observation is computed from, degrees (position error and velocity are rotated into the noisy body frame)."""
    obs_noise_lin_vel: float | None = None
    """Standard deviation of the noise on each world velocity component, m/s. None matches it to the position
    noise: ``VELOCITY_NOISE_PER_S * obs_noise_position`` (0.4/s), the same fraction of its observation scale
    (0.1 m/s against 0.25 m), so 5 mm comes with 2 mm/s."""
    obs_noise_ang_vel: float | None = None
    """Standard deviation of the noise on each body rate, rad/s. None matches it to the attitude noise in the same
    way (0.2 rad/s against 0.5 rad: 0.4/s), so 0.5 degrees comes with 0.2 degrees/s."""
    actuator_tau: float = 0.0
    """Time constant of a first-order lag between the commanded and the delivered force and torque, s; 0 is
    instantaneous. Astrobee's own nozzle servos respond in about ``ASTROBEE_ACTUATOR_TAU_S`` (0.07 s; the
    source is in ``neuroflyer.envs.actuation``)."""
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Centre of mass relative to the geometric centre, body frame, m. The fans' force acts through the geometric
    centre, so an offset c turns a force F into a torque -c x F about the centre of mass. The measured flight unit
    has ``ISS_COM_OFFSET_M`` (3.7, -0.3, -2.5) mm (``iss.config``)."""
    init_lin_vel: float = 0.0
    """Largest initial velocity per world axis, m/s: each episode starts with a velocity uniform in +-this."""
    init_ang_vel: float = 0.0
    """Largest initial body rate per axis, rad/s, drawn the same way."""

    def __post_init__(self):
        length = self.episode_length
        if (
            isinstance(length, bool)
            or not isinstance(length, int | np.integer)
            or not 1 <= length <= MAX_EPISODE_LENGTH
        ):
            raise ConfigError(
                f"episode_length must be a whole number from 1 to {MAX_EPISODE_LENGTH} control steps, got "
                f"{self.episode_length!r}"
            )
        delay = self.action_delay
        if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or delay < 0:
            raise ConfigError(f"action_delay must be a whole number of control steps >= 0, got {delay!r}")
        most = delay + (self.randomization.action_delay_range[1] if self.randomization.enabled else 0)
        if most >= length:
            raise ConfigError(
                f"an action delay of {most} control steps is not shorter than the episode "
                f"({self.episode_length} control steps): no action would act within it"
            )
        for name in (
            "obs_noise_position",
            "obs_noise_attitude_deg",
            "actuator_tau",
            "init_lin_vel",
            "init_ang_vel",
        ):
            _nonnegative(self, name)
        for name in ("obs_noise_lin_vel", "obs_noise_ang_vel"):
            if getattr(self, name) is not None:
                _nonnegative(self, name)
        for name in ("mass_scale", "inertia_scale", "thrust_scale"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive number, got {value!r}")
        com = self.com_offset
        if len(com) != 3 or not all(isinstance(c, int | float) and math.isfinite(c) for c in com):
            raise ConfigError(f"com_offset must be three finite numbers (x, y, z in m), got {com!r}")
        if max(abs(c) for c in com) + self.randomization.com_offset >= HALF_SIZE_M:
            raise ConfigError(
                f"com_offset {com} m puts the centre of mass outside the {2 * HALF_SIZE_M} m cube"
            )
        object.__setattr__(
            self, "com_offset", tuple(float(c) for c in com)
        )  # a list from JSON reads the same

    @property
    def control_dt(self) -> float:
        return self.robot.physics_dt * self.decimation


def _pair(cfg, name: str) -> tuple[float, float]:
    value = getattr(cfg, name)
    if len(value) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) for v in value):
        raise ConfigError(f"randomization.{name} must be two finite numbers (low, high), got {value!r}")
    return value


def _nonnegative_range(cfg, name: str) -> None:
    low, high = _pair(cfg, name)
    if not 0 <= low <= high:
        raise ConfigError(f"randomization.{name} must be 0 <= low <= high, got {getattr(cfg, name)}")


def _nonnegative(cfg, name: str, prefix: str = "") -> None:
    value = getattr(cfg, name)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise ConfigError(f"{prefix}{name} must be a number >= 0, got {value!r}")
