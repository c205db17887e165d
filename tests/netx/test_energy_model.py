"""The energy model on hand-counted operations, the Loihi 2 profiler arithmetic, and the RAPL meter."""

from types import SimpleNamespace

import numpy as np
import pytest

from neuroflyer.apps.report import energy_model
from neuroflyer.apps.report.loihi2 import Loihi2Options, measured_energy, power_figures
from neuroflyer.apps.report.meters import RaplMeter, measure

PJ = 1e-12


def test_sdnn_estimate_by_hand():
    # One Lava step: 100 synops, 10 messages (so 10 active neurons), 146 neuron updates; K = 4 steps.
    e = energy_model.sdnn_estimate(100, 10, 146, 4)
    dynamic_step = 100 * 23.6 * PJ + 10 * 1.7 * PJ + 10 * 81 * PJ + 136 * 52 * PJ
    static_step = 0.25 * 10e-6  # the 10 us barrier dominates 100 x 0.66 ns and 146 x 4 ns
    assert e["energy_source"] == "estimate:loihi-opcount"
    assert e["dynamic_energy_j_per_inference"] == pytest.approx(4 * dynamic_step)
    assert e["static_energy_j_per_inference"] == pytest.approx(4 * static_step)
    assert e["energy_j_per_inference"] == pytest.approx(4 * (dynamic_step + static_step))
    assert e["dynamic_energy_j_per_inference_allin22pj"] == pytest.approx(4 * 100 * 22 * PJ)


def test_chip_step_time_grows_past_the_barrier():
    c = energy_model.LOIHI_OPCOUNT
    assert c.step_time_s(5248, 146) == pytest.approx(10e-6)
    assert c.step_time_s(20_000, 146) == pytest.approx(20_000 * 0.66e-9)
    assert c.step_time_s(0, 5_000) == pytest.approx(5_000 * 4e-9)


def test_ann_estimate_by_hand():
    # The 12-64-64-6 actor: 5,248 MACs, 5,382 weights and biases.
    e = energy_model.ann_estimate(5248, 5382)
    assert e["dynamic_energy_j_per_inference"] == pytest.approx(5248 * 4.6 * PJ + 5382 * 5 * PJ)
    assert e["energy_j_per_inference"] is None and e["static_energy_j_per_inference"] is None
    card = energy_model.model_card()
    assert card["loihi-opcount"]["sources"] and card["ann-45nm"]["sources"]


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


def test_rapl_meter_reads_joules_across_a_wrap(tmp_path):
    domain = tmp_path / "intel-rapl:0"
    domain.mkdir()
    (tmp_path / "intel-rapl:0:0").mkdir()  # a sub-domain (core) is not counted twice
    (domain / "max_energy_range_uj").write_text("1000000\n")
    (domain / "energy_uj").write_text("900000\n")
    meter = RaplMeter(tmp_path)
    (domain / "energy_uj").write_text("100000\n")  # wrapped: 0.1 J to the top, 0.1 J after
    assert meter.read_j() == pytest.approx(0.2)

    def workload():
        (domain / "energy_uj").write_text("600000\n")

    m = measure(meter, workload, idle_w=0.0)
    assert m.total_j == pytest.approx(0.5) and m.dynamic_j == pytest.approx(0.5)


def test_a_meter_makes_the_figures_measured(monkeypatch):
    """Where a meter exists the batched backends' energy is read from it, not estimated."""
    import dataclasses
    import time

    from neuroflyer.apps.report import meters, timing
    from neuroflyer.apps.report.flights import FlightJob, FlightOptions, fly_jobs
    from neuroflyer.envs import eval_env_config

    class TenWatts:
        name = "fake"

        def read_j(self):
            return 10.0 * time.perf_counter()

    monkeypatch.setattr(meters, "find_meter", lambda device="cpu": TenWatts())
    monkeypatch.setattr(timing, "MIN_METER_WINDOW_S", 0.01)
    cfg = dataclasses.replace(eval_env_config("undock"), episode_length=10)
    (record,) = fly_jobs([FlightJob("torch", "undock", cfg, [0])], FlightOptions(), progress=False)
    perf = record["perf"]
    assert perf["energy_source"] == "measured:fake"
    assert perf["energy_j_per_inference"] > 10.0 * perf["latency_ms_per_inference"] * 1e-3 * 0.5
    assert perf["static_energy_j_per_inference"] == pytest.approx(perf["energy_j_per_inference"], rel=0.2)
    edp = perf["energy_j_per_inference"] * perf["latency_ms_per_inference"]  # J x ms = mJ s
    assert perf["edp_mjs_per_inference"] == pytest.approx(edp)
