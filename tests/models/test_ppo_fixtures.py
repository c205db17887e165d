"""The shipped rsl-rl PPO fixtures: 64-64 ReLU actors of `neuroflyer train --env`, one per Gymnasium task the
conversion is measured on, each recording its command and seed, each flying better than a random policy."""

import numpy as np
import pytest

from neuroflyer.envs.gym_env import fly_gym
from neuroflyer.models.actor import ActorController
from neuroflyer.models.gym_actor import load_gym_actor
from neuroflyer.models.shipped import POLICIES

FIXTURES = sorted((POLICIES / "gym").glob("*_ppo.pt"))
TASKS = {"hopper": "Hopper-v4", "walker2d": "Walker2d-v4", "halfcheetah": "HalfCheetah-v4", "ant": "Ant-v4"}


def test_there_is_a_fixture_for_each_of_the_four_tasks():
    assert {p.name.split("_")[0] for p in FIXTURES} == set(TASKS)


@pytest.mark.parametrize("path", FIXTURES, ids=[p.name for p in FIXTURES])
def test_a_fixture_records_its_training_and_beats_a_random_policy(path):
    actor, info = load_gym_actor(path)
    env = TASKS[path.name.split("_")[0]]
    assert info["env"] == env and info["hidden_dims"] == [64, 64] and info["activation"] == "relu"
    assert f"train --env {env} --seed {info['seed']}" in info["command"]
    seed, steps = [100000], 200
    ann = fly_gym(ActorController(actor), env, seed, steps)[0]
    rng = np.random.default_rng(0)
    random = fly_gym(lambda o: rng.uniform(-1, 1, (len(o), info["action_dim"])), env, seed, steps)[0]
    assert ann.return_ > random.return_ + 50
