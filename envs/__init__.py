"""The zero-G Astrobee simulation and its goal-reaching task (MuJoCo + numpy; no torch, no Lava).

One batched environment, :class:`AstrobeeEnv`, serves every consumer: PPO trains on it with thousands of
robots (through ``neuroflyer.train.vec_env``), and every evaluation flight, batched or inside the Lava
environment process, goes through the one episode contract in :mod:`neuroflyer.envs.episode`.

The sizes (``OBS_DIM``, ``ACTION_DIM``) and the task names (``TASKS``) are defined here and nowhere else.
"""

from neuroflyer.envs.astrobee_env import AstrobeeEnv, EnvError, StepResult
from neuroflyer.envs.config import (
    TASKS,
    EnvConfig,
    ObservationConfig,
    RandomizationConfig,
    RewardConfig,
    TaskConfig,
)
from neuroflyer.envs.controller import Controller
from neuroflyer.envs.episode import Episode, EpisodeRecorder, SimulationDiverged, eval_env_config, fly
from neuroflyer.envs.mdp.observations import OBS_DIM
from neuroflyer.envs.robot import ACTION_DIM

__all__ = [
    "ACTION_DIM",
    "OBS_DIM",
    "TASKS",
    "AstrobeeEnv",
    "Controller",
    "EnvConfig",
    "EnvError",
    "Episode",
    "EpisodeRecorder",
    "ObservationConfig",
    "RandomizationConfig",
    "RewardConfig",
    "SimulationDiverged",
    "StepResult",
    "TaskConfig",
    "eval_env_config",
    "fly",
]
