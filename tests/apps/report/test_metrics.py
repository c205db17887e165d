"""The report's metrics on hand-made trajectories: RMSE, final error, axis means, settling time, the 95 % band."""

import numpy as np
import pytest

from neuroflyer.apps.report.metrics import band95, settling_values, stats
from neuroflyer.envs.episode import STEP_DTYPE, Episode


def hand_made_episode() -> Episode:
    """Four control steps whose errors are easy to do by hand."""
    steps = np.zeros(4, dtype=STEP_DTYPE)
    steps["position_error_xyz_m"] = [
        [0.3, -0.4, 0.0],
        [0.0, 0.3, 0.4],
        [0.01, 0.0, 0.0],
        [0.0, -0.003, 0.004],
    ]
    steps["position_error_m"] = np.linalg.norm(steps["position_error_xyz_m"], axis=1)  # 0.5, 0.5, 0.01, 0.005
    steps["orientation_error_xyz_deg"] = [[6.0, 0, 8.0], [0, 3.0, 0], [0.5, 0, 0], [0, 0, 0.2]]
    steps["orientation_error_deg"] = np.linalg.norm(
        steps["orientation_error_xyz_deg"], axis=1
    )  # 10, 3, .5, .2
    steps["goal_quat"] = [1, 0, 0, 0]
    return Episode("undock", 7, steps, control_dt=0.1, episode_length=4)


def test_pose_metrics_by_hand():
    e = hand_made_episode()
    assert e.final_position_m == pytest.approx(0.005)
    assert e.final_orientation_deg == pytest.approx(0.2)
    assert e.rmse_position_m == pytest.approx(np.sqrt((0.25 + 0.25 + 1e-4 + 2.5e-5) / 4))
    assert e.rmse_orientation_deg == pytest.approx(np.sqrt((100 + 9 + 0.25 + 0.04) / 4))
    # The paper's convention: per-axis |final error| averaged over x, y, z ...
    assert e.final_position_m_axis_mean == pytest.approx((0 + 0.003 + 0.004) / 3)
    assert e.final_orientation_deg_axis_mean == pytest.approx(0.2 / 3)
    # ... and per-axis RMSE over the episode, averaged over the axes.
    rx = np.sqrt((0.09 + 0 + 1e-4 + 0) / 4)
    ry = np.sqrt((0.16 + 0.09 + 0 + 9e-6) / 4)
    rz = np.sqrt((0 + 0.16 + 0 + 1.6e-5) / 4)
    assert e.rmse_position_m_axis_mean == pytest.approx((rx + ry + rz) / 3)


def test_settling_time_by_hand():
    e = hand_made_episode()
    # Within 2 cm and 1 deg from step index 2 on (0.01 m, 0.5 deg), which ends at 0.3 s.
    assert e.settling_time_s == pytest.approx(0.3)
    assert e.success
    values, not_settled = settling_values([0.3, None, 1.2], episode_s=20.0)
    assert values == [0.3, 20.0, 1.2] and not_settled == 1


def test_stats_mean_sd_median():
    s = stats([1.0, 2.0, 6.0, None, float("nan")])
    assert s == {"mean": 3.0, "sd": pytest.approx(np.std([1, 2, 6], ddof=1)), "median": 2.0, "n": 3}
    assert stats([4.0])["sd"] == 0.0
    assert stats([None]) is None


def test_band95_is_the_t_interval_of_the_mean():
    x = np.array([[1.0, 10.0], [2.0, 10.0], [3.0, 10.0], [6.0, 10.0]])
    mean, lo, hi = band95(x)
    half = 3.182446305284263 * np.std([1, 2, 3, 6], ddof=1) / 2  # t(0.975, 3) * sd / sqrt(4)
    assert mean == pytest.approx([3.0, 10.0])
    assert lo == pytest.approx([3.0 - half, 10.0]) and hi == pytest.approx([3.0 + half, 10.0])
    one = band95(x[:1])
    assert np.array_equal(one[1], one[0]) and np.array_equal(one[2], one[0])
