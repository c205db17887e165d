import numpy as np

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.models.pd import PDController


def test_pd_flies_the_undock_and_random_goals():
    cfg = eval_env_config("undock")
    ep = fly(PDController(cfg), cfg, [0])[0]
    assert ep.final_position_m < 0.01 and ep.final_orientation_deg < 1.0
    cfg = eval_env_config("random")
    eps = fly(PDController(cfg), cfg, list(range(100)))
    assert np.median([e.final_position_m for e in eps]) < 0.02
    assert np.median([e.final_orientation_deg for e in eps]) < 2.0


def test_pd_saturates_at_the_fan_limits():
    cfg = eval_env_config("undock")
    obs = np.zeros((1, 12))
    obs[0, 6] = 100.0  # 25 m away
    action = PDController(cfg)(obs)
    assert action[0, 0] == 1.0 and np.all(np.abs(action) <= 1.0)
