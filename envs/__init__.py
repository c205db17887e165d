"""The zero-G Astrobee simulation and its goal-reaching task (MuJoCo + numpy; no torch, no Lava).

One batched environment, :class:`AstrobeeEnv`, serves every consumer: PPO trains on it with thousands of
robots (through ``neuroflyer.train.vec_env``), evaluation flies hundreds at once, and the Lava environment
process steps the same class with ``num_envs=1``.
"""

from neuroflyer.envs.astrobee_env import AstrobeeEnv, EnvError, StepResult
from neuroflyer.envs.config import EnvConfig, ObservationConfig, RandomizationConfig, RewardConfig, TaskConfig

__all__ = [
    "AstrobeeEnv",
    "EnvConfig",
    "EnvError",
    "ObservationConfig",
    "RandomizationConfig",
    "RewardConfig",
    "StepResult",
    "TaskConfig",
]
