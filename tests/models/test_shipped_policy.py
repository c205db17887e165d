"""The policy in models/policies/ must fly: every shipped artefact is checked, not just present."""

import numpy as np

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.models.actor import ActorController, load_policy
from neuroflyer.models.shipped import DEFAULT_POLICY


def test_shipped_policy_reaches_unseen_random_goals():
    cfg = eval_env_config("random")
    episodes = fly(ActorController(load_policy(DEFAULT_POLICY).actor), cfg, list(range(200_000, 200_050)))
    assert all(e.success for e in episodes)
    assert np.median([e.final_position_m for e in episodes]) < 0.005
    assert np.median([e.final_orientation_deg for e in episodes]) < 0.2


def test_shipped_policy_is_robust_to_heavier_weaker_robot():
    cfg = eval_env_config("random", mass_scale=1.15, inertia_scale=1.15, thrust_scale=0.85)
    episodes = fly(ActorController(load_policy(DEFAULT_POLICY).actor), cfg, list(range(200_000, 200_050)))
    assert np.mean([e.success for e in episodes]) >= 0.95
