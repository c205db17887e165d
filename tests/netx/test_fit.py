"""The fitting stages: the fit/check split, the fitted gain, the balance of the scales and the threshold search."""

import numpy as np
import pytest
import torch
from torch import nn

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.fit import (
    THRESHOLD_LADDER,
    balance,
    entry_scales,
    fit_thresholds,
    saturate,
    split_calibration,
)
from neuroflyer.netx.neuron_scales import neuron_scales
from neuroflyer.netx.recipe import DEFAULT
from neuroflyer.netx.rescale import apply_scales, float_layers


def test_episodes_split_into_fit_and_check():
    obs = np.arange(4 * 5 * 3, dtype=float).reshape(4, 5, 3)
    cal = split_calibration(obs, 3, 0.25)
    assert cal.fit.shape == (15, 3) and cal.fit_length == 5 and cal.check.shape == (1, 5, 3)
    np.testing.assert_array_equal(cal.check[0], obs[3])
    seq = split_calibration(obs[0], 3, 0.4)  # one sequence: its tail is checked
    assert seq.fit.shape == (3, 3) and seq.fit_length is None and seq.check.shape == (1, 2, 3)
    whole = split_calibration(obs, 3, 0.0)
    assert whole.check is None and whole.judged.shape == obs.shape


def test_the_fitted_gain_keeps_the_12_bit_input_and_a_16_bit_input_message():
    rng = np.random.default_rng(0)
    obs = np.cumsum(rng.normal(scale=2.0, size=(3, 200, 5)), axis=1)
    cal = split_calibration(obs, 5, 0.0)
    gain, fed, limit = saturate(DEFAULT.replace(entry_gains=1.0), cal)
    assert limit == pytest.approx(DEFAULT.obs_headroom * np.abs(obs).max())
    assert gain * limit * fp.WEIGHT_SCALE <= fp.INPUT_INT_LIMIT + 1e-9
    change = np.abs(np.diff(obs, axis=1)).max()
    assert gain * change * DEFAULT.obs_headroom <= DEFAULT.message_target + 1e-9
    assert np.abs(fed).max() <= limit


def test_each_entry_gets_its_own_gain_within_its_12_bits_and_its_16_bit_message(tmp_path):
    rng = np.random.default_rng(0)
    obs = np.cumsum(rng.normal(scale=[0.0, 0.05, 0.0], size=(3, 200, 3)), axis=1)
    obs[..., 0] = rng.normal(scale=2.0, size=(3, 200))  # jumps every step: bounds the common gain
    obs[..., 2] = 0.3  # never changes: keeps the common gain
    cal = split_calibration(obs, 3, 0.0)
    common, _, _ = saturate(DEFAULT.replace(entry_gains=1.0), cal)
    gains, fed, limit = saturate(DEFAULT, cal)
    assert gains.shape == (3,) and gains[0] == pytest.approx(common) and gains[2] == pytest.approx(common)
    assert gains[1] > 2 * common  # the slow entry is quantized finer
    change = DEFAULT.obs_headroom * np.abs(np.diff(obs, axis=1)).max(axis=(0, 1))
    assert (gains * limit * fp.WEIGHT_SCALE <= fp.INPUT_INT_LIMIT + 1e-6).all()  # none saturates before L
    assert (gains[:2] * change[:2] <= DEFAULT.message_target + 1e-9).all()
    capped = entry_scales(DEFAULT.replace(entry_gains=1.5), fed, cal.fit_length, common, limit)
    assert capped[1] == 1.5 and capped.min() == 1.0
    # A converted file's host applies them: the codec holds the common gain and the factors.
    torch.manual_seed(0)
    actor = nn.Sequential(nn.Linear(3, 16), nn.ReLU(), nn.Linear(16, 16), nn.ReLU(), nn.Linear(16, 2))
    from neuroflyer.netx.convert import convert_actor

    c = convert_actor(actor, obs, tmp_path / "a.net", DEFAULT.replace(allow_violations=True))
    assert c.meta.codec.input_gain * c.meta.codec.input_scales == pytest.approx(
        np.asarray(c.scales.input_gain)
    )
    assert c.meta.report["input_scales"] == pytest.approx(list(c.meta.codec.input_scales))


def test_balancing_the_scales_rounds_the_network_no_worse_within_8_bits():
    torch.manual_seed(0)
    actor = nn.Sequential(nn.Linear(6, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 2))
    w = [m.weight.detach().double().numpy() * (2.0 if i else 1.0) for i, m in enumerate(actor[::2])]
    b = [m.bias.detach().double().numpy() for m in actor[::2]]
    obs = np.random.default_rng(1).normal(scale=4.0, size=(2000, 6))  # wide inputs: a small gain
    gain = 0.6
    greedy = neuron_scales(w, b, obs, gain, 30.0, 6.0)
    balanced = balance(w, b, greedy, obs, "")

    def error(scales):
        sw, sb = apply_scales(w, b, scales)
        assert max(np.abs(x).max() for x in (*sw, *sb)) <= fp.WEIGHT_LIMIT
        q = float_layers(
            [fp.quantize_8bit(x) for x in sw], [*map(fp.quantize_8bit, sb), np.zeros(2)], obs * gain
        )
        return np.abs(q[-1] / scales.output - float_layers(w, b, obs)[-1]).mean()

    assert error(balanced) < 0.8 * error(greedy)
    assert all((bal <= gr + 1e-12).all() for bal, gr in zip(balanced.hidden, greedy.hidden, strict=True))


def run_of(mants, added: float, against_ann: float = 0.3) -> dict:
    return {
        "action_error": {"p99": against_ann},
        "added_error": {"p99": added},
        "violations_total": 0,
        "vth_mant": list(mants),
    }


def test_the_threshold_search_finds_the_sparsest_within_the_budget():
    def evaluate(
        mants,
    ):  # an added error growing with each layer's threshold, the second layer's twice as fast
        return run_of(mants, 0.001 * mants[0] + 0.002 * mants[1])

    mants, tried = fit_thresholds(evaluate, 2, budget=0.05)
    assert 0.001 * mants[0] + 0.002 * mants[1] <= 0.05
    for i in range(2):  # one rung more on either layer misses the budget
        up = list(mants)
        up[i] = THRESHOLD_LADDER[THRESHOLD_LADDER.index(up[i]) + 1]
        assert 0.001 * up[0] + 0.002 * up[1] > 0.05
    assert mants == (16, 16) and len(tried) <= len(THRESHOLD_LADDER) + 2


def test_the_search_judges_the_error_the_thresholds_add_not_the_weights_floor():
    def evaluate(mants):  # against the ANN every rung misses 0.02 (the floor); the dead band adds little
        return run_of(mants, 0.0005 * sum(mants), against_ann=0.3 + 0.0001 * sum(mants))

    mants, _ = fit_thresholds(evaluate, 2, budget=0.02)
    assert 0.0005 * sum(mants) <= 0.02 and max(mants) > 0


def test_where_every_rung_breaks_a_limit_the_search_takes_rung_zero():
    def evaluate(mants):
        return dict(run_of(mants, 0.0), violations_total=3)

    assert fit_thresholds(evaluate, 2, budget=0.02)[0] == (0, 0)


@pytest.mark.parametrize("bad", [0.5, 0, float("nan"), True, "64"])
def test_entry_gains_below_one_are_refused(bad):
    from neuroflyer.netx.errors import NetxError

    with pytest.raises(NetxError, match="entry gains must be a number >= 1"):
        DEFAULT.replace(entry_gains=bad).check()
    assert DEFAULT.entry_gains > 1 and DEFAULT.replace(entry_gains=1).check() is None
