"""The Loihi 2 run options and Intel's profiler arithmetic, on made-up profiler readings."""

from types import SimpleNamespace

import numpy as np
import pytest

from neuroflyer.netx.loihi2 import Loihi2Options, measured_energy, power_figures


def test_loihi2_power_arithmetic_subtracts_idle_chips():
    # A Kapoho Point: 8 chips with 2.0 W static together (0.25 W each), 3.0 W total, 100 us per step.
    power = SimpleNamespace(
        total_power=np.array([2.9, 3.1]),
        static_total_power=2.0,
        vdd_power=np.array([1.0]),
        static_vdd_power=0.8,
        vddm_power=np.array([1.5]),
        static_vddm_power=1.0,
        vddio_power=np.array([0.5]),
        static_vddio_power=0.2,
    )
    timing = SimpleNamespace(
        avg_time_per_step=100.0,
        execution_time_per_step=np.array([5.0, 7.0]),
        management_time_per_step=np.array([1.0]),
        host_time_per_step=np.array([90.0, 94.0]),
    )
    fig = power_figures(power, timing, num_chips=8, active_chips=1)
    assert fig["total_power_w"] == pytest.approx(3.0 - 7 * 0.25)  # the 7 idle chips' static draw removed
    assert fig["total_static_power_w"] == pytest.approx(0.25)
    assert fig["total_dynamic_power_w"] == pytest.approx(1.0)
    assert fig["total_energy_j_per_step"] == pytest.approx(1.25 * 100e-6)
    assert fig["total_dynamic_energy_j_per_step"] == pytest.approx(1.0 * 100e-6)
    assert fig["vdd_dynamic_power_w"] == pytest.approx(1.0 - 0.8)
    assert fig["execution_us_per_step"] == 6.0 and fig["host_us_per_step"] == 92.0
    e = measured_energy(fig, steps_per_control=4)
    assert e["energy_source"] == "measured:loihi2power"
    assert e["energy_j_per_inference"] == pytest.approx(4 * 1.25e-4)
    assert e["static_energy_j_per_inference"] == pytest.approx(4 * 0.25e-4)
    assert Loihi2Options(partition="kp").chips == 8 and Loihi2Options(partition="oheogulch").chips == 1
    assert Loihi2Options(power_steps=10_000).power_episode_length(4) == 2500
