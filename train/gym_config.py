"""Training configuration of a Gymnasium task's ReLU actor (``neuroflyer train --env``), as dataclasses.

PPO's settings are rsl-rl's (``neuroflyer.train.config.AlgorithmConfig``) with the defaults of small-batch
MuJoCo locomotion: a few environments, long rollouts, more passes of smaller mini-batches, no value clipping
(returns reach the hundreds, where a 0.2 clip on the value would slow the critic), and rsl-rl's empirical
observation normalisation, which the exported actor carries folded into its first layer.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from neuroflyer.models.actor import ACTIVATION
from neuroflyer.train.config import AlgorithmConfig, ConfigError, PolicyConfig, rsl_rl_dict


def gym_algorithm() -> AlgorithmConfig:
    return AlgorithmConfig(
        num_learning_epochs=10,
        num_mini_batches=8,
        entropy_coef=0.0,
        learning_rate=3.0e-4,
        use_clipped_value_loss=False,
    )


def gym_policy() -> PolicyConfig:
    return PolicyConfig(actor_hidden_dims=[64, 64], critic_hidden_dims=[128, 128], init_noise_std=0.6)


@dataclass
class GymTrainConfig:
    """One training run on a Gymnasium task; saved as ``config.json`` beside its checkpoints."""

    env: str = "Hopper-v4"
    """The Gymnasium id (flat Box observations and actions)."""
    seed: int = 1
    """Seeds torch, numpy and environment i's first reset (``seed + i``)."""
    num_envs: int = 8
    """Environments stepped per control step (one after another, in this process)."""
    iterations: int = 200
    """PPO iterations."""
    num_steps_per_env: int = 256
    """Control steps collected per environment per iteration."""
    save_interval: int = 50
    """Write a checkpoint every this many iterations (and always at the end)."""
    torch_threads: int = 1
    """Torch intra-op threads (these networks are small: one is usually fastest)."""
    empirical_normalization: bool = True
    """rsl-rl's running observation normaliser; folded into the exported actor's first layer."""
    policy: PolicyConfig = field(default_factory=gym_policy)
    """Actor-critic networks (the actor: ReLU, a linear output)."""
    algorithm: AlgorithmConfig = field(default_factory=gym_algorithm)
    """PPO hyperparameters."""

    def validate(self) -> GymTrainConfig:
        """Raise ``ConfigError`` for a run that cannot start; returns ``self``."""
        for name, (low, high) in _BOUNDS.items():
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
                raise ConfigError(f"{name} must be a whole number in [{low}, {high}], got {value!r}")
        if self.policy.activation != ACTIVATION:
            raise ConfigError(
                f"the actor must be {ACTIVATION} for the SDNN conversion, not {self.policy.activation}"
            )
        if not self.policy.actor_hidden_dims or not all(
            1 <= d <= 4096 for d in self.policy.actor_hidden_dims
        ):
            raise ConfigError(
                f"actor hidden widths must be in [1, 4096], got {self.policy.actor_hidden_dims}"
            )
        return self

    def to_rsl_rl(self) -> dict:
        return rsl_rl_dict(self)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


_BOUNDS = {
    "seed": (0, 2**32 - 1),
    "num_envs": (1, 1024),
    "iterations": (1, 10**6),
    "num_steps_per_env": (1, 10**5),
    "save_interval": (1, 10**6),
    "torch_threads": (1, 1024),
}
"""Bounds of the top-level counts."""
