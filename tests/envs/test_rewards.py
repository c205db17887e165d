import numpy as np

from neuroflyer.envs.config import RewardConfig
from neuroflyer.envs.mdp import rewards


def test_reward_terms_on_hand_made_values():
    cfg = RewardConfig()
    z = np.zeros((1, 3))
    terms = rewards.reward_terms(
        cfg,
        distance=np.array([0.0]),
        angle=np.array([0.0]),
        prev_distance=np.array([0.01]),
        prev_angle=np.array([0.0]),
        lin_vel=np.array([[0.1, 0, 0]]),
        ang_vel=z,
        action=np.array([[1.0, 0, 0, 0, 0, 0]]),
    )
    np.testing.assert_allclose(terms["position_fine"], 0.1)  # 0.1 * (1 - tanh 0)
    np.testing.assert_allclose(terms["position_progress"], 0.1 * 10 * 0.01)
    np.testing.assert_allclose(terms["lin_vel"], 0.1 * -0.05 * 1.0)
    np.testing.assert_allclose(terms["action"], 0.1 * -0.02)


def test_reward_is_higher_at_the_goal():
    kw = dict(
        prev_distance=np.zeros(2), prev_angle=np.zeros(2), lin_vel=np.zeros((2, 3)), ang_vel=np.zeros((2, 3))
    )
    terms = rewards.reward_terms(
        RewardConfig(),
        distance=np.array([0.0, 0.3]),
        angle=np.array([0.0, 0.5]),
        action=np.zeros((2, 6)),
        **kw,
    )
    total = sum(terms.values())
    assert total[0] > total[1]
