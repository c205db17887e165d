"""The policy in models/policies/ must fly: every shipped artefact is checked, not just present."""

import numpy as np

from neuroflyer.apps.controllers import DEFAULT_POLICY, TorchController
from neuroflyer.apps.episodes import eval_env_config, fly_batch


def test_shipped_policy_reaches_unseen_random_goals():
    cfg = eval_env_config("random")
    episodes = fly_batch(TorchController(DEFAULT_POLICY), cfg, list(range(200_000, 200_050)))
    assert all(e.success for e in episodes)
    assert np.median([e.final_position_m for e in episodes]) < 0.005
    assert np.median([e.final_orientation_deg for e in episodes]) < 0.2


def test_shipped_policy_is_robust_to_heavier_weaker_robot():
    cfg = eval_env_config("random", mass_scale=1.15, inertia_scale=1.15, thrust_scale=0.85)
    episodes = fly_batch(TorchController(DEFAULT_POLICY), cfg, list(range(200_000, 200_050)))
    assert np.mean([e.success for e in episodes]) >= 0.95
