"""Configuration of the environment: timing, task, observation scales, reward weights, domain randomisation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuroflyer.envs.robot import RobotConfig

TASKS = ("undock", "random")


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
    """Domain randomisation, drawn per robot at every reset. Off by default; training turns it on."""

    enabled: bool = False
    """Draw new dynamics at each reset."""
    mass_range: tuple[float, float] = (0.8, 1.2)
    """Mass is multiplied by U(low, high)."""
    inertia_range: tuple[float, float] = (0.8, 1.2)
    """Each principal moment is multiplied by its own U(low, high)."""
    thrust_range: tuple[float, float] = (0.8, 1.25)
    """Force and torque limits are multiplied by U(low, high) (Astrobee's GNC sim allows 25 % thrust error)."""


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

    @property
    def control_dt(self) -> float:
        return self.robot.physics_dt * self.decimation
