"""The hidden layers' bias correction (``netx.layer_bias``): each neuron's mean input with 8-bit weights is the
float network's, given the rounded layers before it, and ``convert`` writes exactly those biases."""

import numpy as np
import pytest
import torch
from test_convert_api import episodes, mlp

from neuroflyer.errors import NeuroflyerError
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.layer_bias import corrected_biases
from neuroflyer.netx.recipe import ASTROBEE, DEFAULT, PLAIN
from neuroflyer.netx.rescale import ScaleLimits

LIMIT = ScaleLimits().weight
"""The bias range the scale stage keeps to, which ``convert`` passes on."""
BIAS_STEP = fp.WEIGHT_STEP / fp.WEIGHT_SCALE
"""The 8-bit rounding's step (``fixed_point.quantize_8bit``): a corrected mean is within half of it."""


def network(seed=0, sizes=(6, 40, 40, 2)):
    rng = np.random.default_rng(seed)
    weights = [rng.uniform(-0.7, 0.7, (b, a)) for a, b in zip(sizes[:-1], sizes[1:], strict=False)]
    biases = [rng.uniform(-0.5, 0.5, b) for b in sizes[1:-1]]
    x = rng.uniform(0.0, 3.0, (500, sizes[0]))  # mostly of one sign: the rounding errors add up
    return weights, biases, x


def mean_inputs(weights, biases, x, rounded: bool):
    """Each hidden layer's mean input over ``x``: the float network's, or the 8-bit one's with ``biases``."""
    h = np.rint(x * 64) / 64 if rounded else x
    means = []
    for w, b in zip(weights[:-1], biases, strict=True):
        z = h @ (fp.quantize_8bit(w) if rounded else w).T + (fp.quantize_8bit(b) if rounded else b)
        means.append(z.mean(axis=0))
        h = np.maximum(z, 0.0)
    return means


def test_each_hidden_neurons_mean_input_is_the_float_networks_within_half_a_bias_step():
    weights, biases, x = network()
    target = mean_inputs(weights, biases, x, rounded=False)
    before = mean_inputs(weights, biases, x, rounded=True)
    corrected = corrected_biases(weights, biases, x, LIMIT)
    after = mean_inputs(weights, corrected, x, rounded=True)
    for t, b, a in zip(target, before, after, strict=True):
        assert np.abs(b - t).max() > BIAS_STEP  # the rounding left offsets larger than a bias step
        assert np.abs(a - t).max() <= BIAS_STEP / 2 + 1e-12
    assert all(len(c) == len(b) for c, b in zip(corrected, biases, strict=True))


def test_a_correction_stays_within_the_bias_range():
    weights, biases, x = network(seed=1)
    biases = [np.full_like(b, LIMIT) for b in biases]  # every bias already at the edge of the range
    for c in corrected_biases(weights, biases, x, LIMIT):
        assert np.abs(c).max() <= LIMIT


def test_the_default_corrects_the_hidden_biases_and_the_astrobee_presets_do_not(tmp_path):
    from neuroflyer.netx.convert import convert_actor
    from neuroflyer.netx.finetune.netx_file import read_params
    from neuroflyer.netx.rescale import apply_scales

    assert DEFAULT.layer_bias_correction and not ASTROBEE.layer_bias_correction
    assert not PLAIN.layer_bias_correction
    with pytest.raises(NeuroflyerError, match="layer bias correction must be True or False"):
        DEFAULT.replace(layer_bias_correction="yes").check()
    obs, actor = episodes(), mlp()
    recipe = DEFAULT.replace(threshold=0.1, action_error=0.05)
    conv = convert_actor(actor, obs, tmp_path / "c.net", recipe)
    plain = convert_actor(actor, obs, tmp_path / "p.net", recipe.replace(layer_bias_correction=False))
    linears = [m for m in actor if isinstance(m, torch.nn.Linear)]
    weights = [m.weight.detach().double().numpy() for m in linears]
    biases = [m.bias.detach().double().numpy() for m in linears]
    sw, sb = apply_scales(weights, biases, conv.scales)
    codec = conv.meta.codec
    fit = obs[:3].reshape(-1, obs.shape[2])  # 4 episodes: the first 3 fit, the last one checks
    fed = np.clip(fit, -codec.obs_limit, codec.obs_limit) if codec.obs_limit else fit
    expected = corrected_biases(sw, sb, fed * np.asarray(conv.scales.input_gain), LIMIT)
    written = read_params(conv.path)[0].biases
    uncorrected = read_params(plain.path)[0].biases
    for w, e, u in zip(written, expected, uncorrected, strict=True):
        assert np.array_equal(w, fp.quantize_8bit(e))  # the file holds exactly the corrected biases
        assert not np.array_equal(w, u)
