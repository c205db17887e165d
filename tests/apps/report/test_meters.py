"""The RAPL meter, and a meter's figures replacing the estimate in a flight's record."""

import pytest

from neuroflyer.apps.report.meters import RaplMeter, measure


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
