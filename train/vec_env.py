"""rsl-rl 2.3.3 ``VecEnv`` adapter over the batched numpy environment, with the goal curriculum."""

from __future__ import annotations

from collections import deque

import numpy as np
import torch
from rsl_rl.env import VecEnv

from neuroflyer.envs import AstrobeeEnv, EnvConfig
from neuroflyer.train.config import CurriculumConfig

_EMPTY = torch.zeros(0)


class AstrobeeVecEnv(VecEnv):
    """Torch tensors in and out; everything else is ``AstrobeeEnv``, the same code the Lava process runs."""

    def __init__(
        self,
        env_cfg: EnvConfig,
        num_envs: int,
        seed: int = 0,
        curriculum: CurriculumConfig | None = None,
    ):
        self.env = AstrobeeEnv(env_cfg, num_envs=num_envs, seed=seed)
        self.cfg = env_cfg
        self.num_envs = num_envs
        self.num_actions = 6
        self.max_episode_length = env_cfg.episode_length
        self.device = torch.device("cpu")
        self.curriculum = curriculum or CurriculumConfig(enabled=False)
        self._successes: deque[bool] = deque(maxlen=self.curriculum.window)
        if self._curriculum_on:
            self.env.difficulty = self.curriculum.start
            self.env.reset()
        self._obs = torch.from_numpy(self.env.observe()).float()

    @property
    def _curriculum_on(self) -> bool:
        return self.curriculum.enabled and self.cfg.task.name == "random"

    def curriculum_state(self) -> dict:
        """The curriculum's progress, saved with each checkpoint: the goal-range fraction and the success window."""
        return {"difficulty": float(self.env.difficulty), "successes": [bool(s) for s in self._successes]}

    def restore_curriculum(self, state: dict) -> None:
        """Continue the curriculum where ``state`` left it; every robot starts a new episode at that difficulty."""
        if not self._curriculum_on:
            return
        self.env.difficulty = float(state["difficulty"])
        self._successes.clear()
        self._successes.extend(bool(s) for s in state["successes"])
        self.reset()

    # rsl-rl writes this to spread the robots' episode phases; it is the environment's own step counter.
    @property
    def episode_length_buf(self) -> torch.Tensor:
        return torch.from_numpy(self.env.step_count)

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.step_count[:] = value.cpu().numpy()

    def get_observations(self) -> tuple[torch.Tensor, dict]:
        return self._obs, {"observations": {}}

    def reset(self) -> tuple[torch.Tensor, dict]:
        self._obs = torch.from_numpy(self.env.reset()).float()
        return self.get_observations()

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        result = self.env.step(actions.detach().cpu().double().numpy())
        self._obs = torch.from_numpy(result.obs).float()
        dones = torch.from_numpy(result.terminated | result.truncated).long()
        extras = {
            "observations": {},
            "time_outs": torch.from_numpy(result.truncated).float(),
            "log": self._log(result.info),
        }
        return self._obs, torch.from_numpy(result.reward).float(), dones, extras

    def _log(self, info: dict) -> dict:
        # rsl-rl concatenates each key over an iteration's steps and averages it, so steps where no episode
        # ended contribute empty tensors and the mean is over the episodes that ended.
        ep = info.get("episode")
        log = {"/curriculum/difficulty": torch.tensor(self.env.difficulty)}
        for key in ("final_position_m", "final_orientation_deg", "success"):
            log[f"/episode/{key}"] = (
                _EMPTY if ep is None else torch.from_numpy(ep[key].astype(np.float64)).float()
            )
        if ep is not None:
            self._update_curriculum(ep["success"])
        return log

    def _update_curriculum(self, successes: np.ndarray) -> None:
        if not self._curriculum_on or self.env.difficulty >= 1.0:
            return
        self._successes.extend(successes.tolist())
        window_full = len(self._successes) == self._successes.maxlen
        if window_full and np.mean(self._successes) >= self.curriculum.promote_at:
            self.env.difficulty = min(1.0, self.env.difficulty + self.curriculum.step)
            self._successes.clear()

    def close(self) -> None:
        self.env.close()
