"""rsl-rl 2.3.3 ``VecEnv`` over N Gymnasium environments, stepped one after another, each reset when it ends."""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv

from neuroflyer.envs.gym_env import clip_action, env_dims, make_env


class GymVecEnv(VecEnv):
    """N copies of one Gymnasium task; env i is reset with seed ``seed + i`` first, then unseeded (its own
    stream goes on). Actions are clipped to the action space; an episode that ends is reset at once and its
    next episode's first observation returned, with ``time_outs`` marking truncations (rsl-rl bootstraps them).
    """

    def __init__(self, env_id: str, num_envs: int, seed: int = 0):
        self.envs = [make_env(env_id) for _ in range(num_envs)]
        self.cfg = {"env": env_id}
        self.num_envs = num_envs
        self.obs_dim, self.num_actions = env_dims(self.envs[0])
        spec = self.envs[0].spec
        self.max_episode_length = int(spec.max_episode_steps or 1000) if spec is not None else 1000
        self.device = torch.device("cpu")
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        for i, env in enumerate(self.envs):
            env.action_space.seed(seed + i)
        self._obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(self.envs)]).astype(np.float32)

    def get_observations(self) -> tuple[torch.Tensor, dict]:
        return torch.from_numpy(self._obs), {"observations": {}}

    def reset(self) -> tuple[torch.Tensor, dict]:
        self._obs = np.stack([e.reset()[0] for e in self.envs]).astype(np.float32)
        self.episode_length_buf.zero_()
        return self.get_observations()

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        acts = actions.detach().cpu().double().numpy()
        rewards = np.zeros(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, bool)
        time_outs = np.zeros(self.num_envs, bool)
        for i, env in enumerate(self.envs):
            obs, reward, terminated, truncated, _ = env.step(clip_action(env, acts[i]))
            rewards[i], dones[i] = reward, terminated or truncated
            time_outs[i] = truncated and not terminated
            if dones[i]:
                obs, _ = env.reset()
            self._obs[i] = obs
        self.episode_length_buf += 1
        self.episode_length_buf[torch.from_numpy(dones)] = 0
        extras = {"observations": {}, "time_outs": torch.from_numpy(time_outs).float(), "log": {}}
        return (
            torch.from_numpy(self._obs.copy()),
            torch.from_numpy(rewards),
            torch.from_numpy(dones).long(),
            extras,
        )

    def close(self) -> None:
        for env in self.envs:
            env.close()
