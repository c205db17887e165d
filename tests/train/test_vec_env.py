import numpy as np
import torch

from neuroflyer.envs import EnvConfig
from neuroflyer.train.config import CurriculumConfig
from neuroflyer.train.vec_env import AstrobeeVecEnv


def test_rsl_rl_contract():
    env = AstrobeeVecEnv(EnvConfig(episode_length=3), num_envs=8)
    obs, extras = env.get_observations()
    assert obs.shape == (8, 12) and obs.dtype == torch.float32 and "observations" in extras
    for _ in range(3):
        obs, rew, dones, extras = env.step(torch.zeros(8, 6))
    assert rew.shape == (8,) and dones.shape == (8,) and extras["time_outs"].shape == (8,)
    assert dones.all() and extras["time_outs"].all()
    assert len(extras["log"]["/episode/success"]) == 8
    env.episode_length_buf = torch.full((8,), 2)
    assert env.env.step_count.tolist() == [2] * 8


def test_curriculum_grows_goal_ranges_on_success():
    cur = CurriculumConfig(start=0.3, step=0.1, promote_at=0.5, window=4)
    env = AstrobeeVecEnv(EnvConfig(), num_envs=4, curriculum=cur)
    assert env.env.difficulty == 0.3
    env._update_curriculum(torch.ones(4, dtype=torch.bool).numpy())
    assert abs(env.env.difficulty - 0.4) < 1e-12
    env._update_curriculum(torch.zeros(4, dtype=torch.bool).numpy())
    assert abs(env.env.difficulty - 0.4) < 1e-12


def test_curriculum_state_restores_difficulty_and_window():
    cur = CurriculumConfig(start=0.3, step=0.1, promote_at=0.5, window=4)
    env = AstrobeeVecEnv(EnvConfig(), num_envs=4, curriculum=cur)
    state = {"difficulty": 0.7, "successes": [True, False, True]}
    env.restore_curriculum(state)
    assert env.curriculum_state() == state
    # The goals are drawn again at the restored difficulty (0.5 m position range scaled by 0.7).
    assert np.all(np.abs(env.env.goal_pos) <= 0.5 * 0.7 + 1e-12)
    env._update_curriculum(np.array([True]))  # the window fills: 3 of 4 successes promote
    assert abs(env.env.difficulty - 0.8) < 1e-12
