"""The host's dither: zero mean over two control steps, and signs that make a PD-like action swing, not cancel."""

import numpy as np

from neuroflyer.envs import OBS_DIM
from neuroflyer.netx.dither import DITHER_SIGNS, dither_offset


def test_dither_flips_every_control_step_and_has_zero_mean():
    d = dither_offset(np.arange(6), 0.002)
    assert d.shape == (6, OBS_DIM)
    np.testing.assert_array_equal(d[0], 0.002 * DITHER_SIGNS)
    np.testing.assert_array_equal(d[1], -d[0])
    np.testing.assert_array_equal(d[0] + d[1], np.zeros(OBS_DIM))
    assert not dither_offset(np.arange(3), 0.0).any()


def test_position_and_velocity_dithers_push_a_pd_action_the_same_way():
    vel, rate, pos, att = DITHER_SIGNS.reshape(4, 3)
    # a = Kp e - Kd v per axis: e and v of opposite signs add up.
    np.testing.assert_array_equal(pos, -vel)
    np.testing.assert_array_equal(att, -rate)
    assert set(np.abs(DITHER_SIGNS)) == {1.0} and abs(vel.sum()) == 1  # axes alternate


def test_the_default_amplitude_follows_the_largest_hidden_threshold():
    from neuroflyer.netx.dither import default_dither

    assert default_dither((0.1, 0.1)) == 0.0015
    assert default_dither((0.0, 0.025)) == default_dither((0.025, 0.025)) == 0.015 * 0.025
    assert default_dither((0.0, 0.0)) == 0.0
