"""Training configuration as dataclasses, turned into the nested dict rsl-rl 2.3.3 expects.

Defaults start from Isaac Lab's quadcopter / reach PPO settings and were tuned on this task (see
``shared/research/ppo_prototype.md``): 24 steps per robot and iteration, 5 epochs of 4 mini-batches, an adaptive
learning rate held near a KL of 0.01.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field

from neuroflyer.envs.config import (
    EnvConfig,
    ObservationConfig,
    RandomizationConfig,
    RewardConfig,
    TaskConfig,
)
from neuroflyer.envs.robot import RobotConfig
from neuroflyer.errors import ConfigError
from neuroflyer.models.actor import ACTIVATION, HIDDEN_DIMS
from neuroflyer.train.limits import max_num_envs

TRAINING_RANDOMIZATION = RandomizationConfig(
    enabled=True,
    thrust_range=(0.75, 1.25),
    action_delay_range=(0, 2),
    actuator_tau_range=(0.0, 0.15),
    obs_noise_position_range=(0.0, 0.003),
    obs_noise_attitude_deg_range=(0.0, 0.3),
    com_offset=0.005,
    init_lin_vel=0.05,
    init_ang_vel=0.05,
)
"""What training randomises, per robot and episode: mass and inertia x U(0.8, 1.2), thrust x U(0.75, 1.25) (below
Astrobee's 2500 RPM mode, 0.8), 0-2 control steps of action delay, an actuator lag up to 0.15 s (Astrobee's
servos: 0.07 s), sensor noise up to 3 mm and 0.3 degrees, the centre of mass anywhere within 5 mm of the centre
per axis (the flight unit's is within 3.7 mm), and initial velocities up to 0.05 m/s and 0.05 rad/s per axis.

The noise stays below the stress suite's 5 mm and 0.5 degrees on purpose: training tunes the policy averaged
over the noise it sees, so a ReLU network's noise-free output has its zero (where the robot comes to rest) off
the goal by an amount that grows with the noise's variance (``models/policies/README.md``)."""


@dataclass
class PolicyConfig:
    """rsl-rl ``ActorCritic`` arguments. The actor shape and activation are fixed by the SDNN conversion."""

    actor_hidden_dims: list[int] = field(default_factory=lambda: list(HIDDEN_DIMS))
    """Hidden widths of the actor (12 -> 64 -> 64 -> 6)."""
    critic_hidden_dims: list[int] = field(default_factory=lambda: [128, 128])
    """Hidden widths of the critic (never exported, so it may be wider)."""
    activation: str = ACTIVATION
    """Activation of both networks; ReLU, because netx's Sigma-Delta neurons are rectifying."""
    init_noise_std: float = 1.0
    """Initial standard deviation of the Gaussian action noise."""


@dataclass
class AlgorithmConfig:
    """rsl-rl ``PPO`` arguments."""

    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Mini-batches per pass."""
    clip_param: float = 0.2
    """PPO's ratio clip."""
    gamma: float = 0.99
    """Discount (a 10 s horizon at 10 Hz)."""
    lam: float = 0.95
    """GAE lambda."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.001
    """Weight of the entropy bonus."""
    learning_rate: float = 1.0e-3
    """Initial Adam learning rate."""
    max_grad_norm: float = 1.0
    """Gradient clip."""
    use_clipped_value_loss: bool = True
    """Clip the value update like the policy's."""
    schedule: str = "adaptive"
    """``adaptive`` moves the learning rate to hold the KL near ``desired_kl``."""
    desired_kl: float = 0.01
    """Target KL for the adaptive schedule."""


@dataclass
class CurriculumConfig:
    """Random goals start close and grow as the policy succeeds (as the APIARY flight policy was trained)."""

    enabled: bool = True
    """Use the curriculum."""
    start: float = 0.3
    """Initial fraction of the goal ranges."""
    step: float = 0.1
    """Increase of that fraction each time the success rate clears ``promote_at``."""
    promote_at: float = 0.5
    """Success rate (2 cm, 1 degree at the end of an episode) over the last ``window`` episodes to promote."""
    window: int = 512
    """Episodes over which the success rate is measured."""


@dataclass
class TrainConfig:
    """One training run; saved as ``config.json`` beside its checkpoints so the run can be reproduced."""

    seed: int = 1
    """Seeds torch, the environment's goal stream and its domain randomisation."""
    num_envs: int = 1024
    """Robots simulated in parallel (1024 was fastest in wall clock on 2 cores)."""
    iterations: int = 400
    """PPO iterations."""
    num_steps_per_env: int = 24
    """Control steps collected per robot per iteration."""
    save_interval: int = 50
    """Write a checkpoint every this many iterations (and always at the end and on Ctrl-C)."""
    torch_threads: int = 2
    """Torch intra-op threads (``neuroflyer bench train`` compares counts; on a loaded machine 1 can be faster)."""
    init_at_random_ep_len: bool = True
    """Spread the robots' episode phases so that resets do not arrive in waves."""
    empirical_normalization: bool = False
    """Off: the observation scales are fixed in the environment, which the SDNN conversion relies on."""
    env: EnvConfig = field(default_factory=lambda: EnvConfig(randomization=TRAINING_RANDOMIZATION))
    """Environment, with domain randomisation over dynamics and flight conditions on."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """Actor-critic networks."""
    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    """PPO hyperparameters."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """Goal-range curriculum."""

    def validate(self) -> TrainConfig:
        """Raise ``ConfigError`` for a run that cannot start or would save nothing useful; returns ``self``."""
        for name, least in _AT_LEAST.items():
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                raise ConfigError(f"{name} must be a whole number of at least {least}, got {value!r}")
            if value > _AT_MOST[name]():
                raise ConfigError(f"{name} must be at most {_AT_MOST[name]()}, got {value!r}")
        actor = (self.policy.activation, tuple(self.policy.actor_hidden_dims))
        if actor != (ACTIVATION, HIDDEN_DIMS):
            raise ConfigError(
                f"the actor must be {ACTIVATION} {list(HIDDEN_DIMS)} for the SDNN conversion, "
                f"not {actor[0]} {list(actor[1])}"
            )
        return self

    def to_rsl_rl(self) -> dict:
        return rsl_rl_dict(self)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        """Inverse of ``to_dict``; unknown keys are an error so a stale or mistyped config cannot load quietly."""
        return _from_dict(cls, d)


# Lower bounds of the top-level counts (0 robots crash MuJoCo; 0 iterations would save an untrained policy).
_AT_LEAST = {
    "seed": 0,
    "num_envs": 1,
    "iterations": 1,
    "num_steps_per_env": 1,
    "save_interval": 1,
    "torch_threads": 1,
}

_AT_MOST = {
    "seed": lambda: 2**32 - 1,  # numpy's and MuJoCo's seeds are 32-bit
    "num_envs": max_num_envs,  # half this machine's memory
    "iterations": lambda: 10**6,
    "num_steps_per_env": lambda: 10**4,  # a rollout of 1000 s per robot
    "save_interval": lambda: 10**6,
    "torch_threads": lambda: 1024,
}
"""Upper bounds of the same counts (the command line's are tighter, ``neuroflyer.apps.bounds``)."""

_NESTED = {
    "env": EnvConfig,
    "policy": PolicyConfig,
    "algorithm": AlgorithmConfig,
    "curriculum": CurriculumConfig,
    "robot": RobotConfig,
    "task": TaskConfig,
    "observation": ObservationConfig,
    "reward": RewardConfig,
    "randomization": RandomizationConfig,
}


def _from_dict(cls, d: dict):
    if not isinstance(d, dict):
        raise ConfigError(f"{cls.__name__}: expected a mapping of settings, got {d!r}")
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(d) - set(names)
    if unknown:
        raise ConfigError(f"{cls.__name__}: unknown configuration keys {sorted(unknown)}")
    kwargs = {}
    for key, value in d.items():
        if key in _NESTED and isinstance(value, dict):
            value = _from_dict(_NESTED[key], value)
        elif isinstance(value, list) and isinstance(names[key].default, tuple):
            value = tuple(value)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a section given as a plain value, or a required field missing
        raise ConfigError(f"{cls.__name__}: {exc}") from exc


def rsl_rl_dict(cfg) -> dict:
    """The runner's dict of a training config (``TrainConfig`` or ``GymTrainConfig``: seed, rollout length,
    save interval, normalisation, policy and algorithm); a fresh one each call, since rsl-rl pops
    ``class_name`` out of it while it builds the runner."""
    return copy.deepcopy(
        {
            "seed": cfg.seed,
            "num_steps_per_env": cfg.num_steps_per_env,
            "save_interval": cfg.save_interval,
            "empirical_normalization": cfg.empirical_normalization,
            "logger": "tensorboard",
            "policy": {"class_name": "ActorCritic", **dataclasses.asdict(cfg.policy)},
            "algorithm": {"class_name": "PPO", **dataclasses.asdict(cfg.algorithm)},
        }
    )
