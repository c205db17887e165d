"""Slow: a short training run must learn to reach goals (run with ``./nf pytest -m slow``)."""

import json

import numpy as np
import pytest

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.models.actor import ActorController, load_policy
from neuroflyer.train.config import TrainConfig
from neuroflyer.train.runner import train


@pytest.mark.slow
def test_short_training_clears_a_reward_and_error_threshold(tmp_path):
    cfg = TrainConfig(num_envs=512, iterations=120, save_interval=1000)
    last = train(cfg, tmp_path, command="test")
    env_cfg = eval_env_config("random")
    episodes = fly(ActorController(load_policy(last).actor), env_cfg, list(range(100_000, 100_020)))
    median_cm = 100 * np.median([e.final_position_m for e in episodes])
    assert median_cm < 5.0, f"median final error {median_cm:.2f} cm after 120 iterations"
    assert json.loads((tmp_path / "config.json").read_text())["num_envs"] == 512


def test_same_seed_trains_the_same_weights(tmp_path):
    cfg = TrainConfig(num_envs=16, iterations=2, num_steps_per_env=8, save_interval=1000, torch_threads=1)
    a = load_policy(train(cfg, tmp_path / "a", command="test")).actor.state_dict()
    b = load_policy(train(cfg, tmp_path / "b", command="test")).actor.state_dict()
    for key in a:
        assert (a[key] == b[key]).all(), key
