"""The host's dither: zero mean over two control steps, on the rotation entries only, with signs that make a
PD-like torque swing, not cancel."""

import numpy as np
import pytest

from neuroflyer.netx.dither import DITHER_SIGNS


def test_attitude_and_rate_dithers_push_a_pd_torque_the_same_way_and_translation_is_left_alone():
    vel, rate, pos, att = DITHER_SIGNS.reshape(4, 3)
    # torque = Kp e - Kd w per axis: e and w of opposite signs add up.
    np.testing.assert_array_equal(att, -rate)
    assert set(np.abs(att)) == {1.0} and abs(att.sum()) == 1  # axes alternate
    assert not vel.any() and not pos.any()


def test_the_default_amplitude_follows_the_largest_hidden_thresholds_mantissa():
    from neuroflyer.netx.dither import default_dither

    assert default_dither((6, 6)) == pytest.approx(0.0035)
    assert default_dither((0, 1)) == default_dither((1, 1)) == pytest.approx(0.0035 / 6)
    assert default_dither((0, 0)) == default_dither(()) == 0.0
