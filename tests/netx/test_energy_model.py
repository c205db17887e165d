"""The energy model on hand-counted operations."""

import pytest

from neuroflyer.netx import energy_model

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


def test_the_allin_figure_is_one_constant_in_both_units():
    assert energy_model.allin_dynamic_energy_nj(1000) == pytest.approx(22.0)
    assert energy_model.LOIHI2_ALLIN_SYNOP_J == pytest.approx(22 * PJ)
