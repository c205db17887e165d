"""The shipped stable-baselines3 fixtures: plain-tensor actor files of SB3's TD3/SAC 256-256 actors that fly."""

import numpy as np
import pytest
import torch

from neuroflyer.envs.gym_env import fly_gym
from neuroflyer.models.actor import ActorController
from neuroflyer.models.gym_actor import load_gym_actor
from neuroflyer.models.shipped import POLICIES

FIXTURES = sorted((POLICIES / "gym").glob("*_td3.pt")) + sorted((POLICIES / "gym").glob("*_sac.pt"))


def test_there_are_fixtures_of_two_tasks():
    assert len({p.name.split("_")[0] for p in FIXTURES}) >= 2, FIXTURES


@pytest.mark.parametrize("path", FIXTURES, ids=[p.name for p in FIXTURES])
def test_a_fixture_is_a_tanh_headed_256_256_relu_actor_that_beats_a_random_policy(path):
    actor, info = load_gym_actor(path)
    algo = path.stem.split("_")[-1]
    assert info["trainer"] == f"stable-baselines3 2.3.2 {algo.upper()}" and info["head"] == "tanh"
    assert info["hidden_dims"] == [256, 256] and isinstance(actor[-1], torch.nn.Tanh)
    assert f"--algo {algo} --env {info['env']}" in info["command"] and len(info["sb3_sha256"]) == 64
    seed, steps = [100000], 200
    ann = fly_gym(ActorController(actor), info["env"], seed, steps)[0]
    rng = np.random.default_rng(0)
    n = info["action_dim"]
    random = fly_gym(lambda o: rng.uniform(-1, 1, (len(o), n)), info["env"], seed, steps)[0]
    assert ann.return_ > random.return_ + 50
