import h5py
import numpy as np
import pytest
import torch
from torch import nn

from neuroflyer.models.actor import make_actor
from neuroflyer.netx.actor_layout import actor_parameters
from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import GROUP, read_metadata
from neuroflyer.netx.recipe import PLAIN
from neuroflyer.netx.rescale import choose_scales, scaled_float_actions
from neuroflyer.netx.validate import load_astrobee_sdnn


def test_export_round_trip_netx_loads_the_file(exported):
    from lava.lib.dl import netx
    from lava.proc.sdn.process import Delta, Sigma, SigmaDelta

    net = netx.hdf5.Network(net_config=str(exported.path))
    try:
        neurons = [type(layer.neuron) for layer in net.layers]
        assert neurons == [Delta, SigmaDelta, SigmaDelta, Sigma]
        assert [layer.neuron.shape for layer in net.layers] == [(12,), (64,), (64,), (6,)]
        assert net.layers[1].synapse.weights.init.shape == (64, 12)
        assert net.layers[1].neuron.vth.init == 6 << 12  # threshold 0.1 -> vThMant 6
    finally:
        net.net_config.f.close()
    with h5py.File(exported.path, "r") as h5:
        assert GROUP in h5
        assert "bias" in h5["layer/1"] and "bias" in h5["layer/2"] and "bias" not in h5["layer/3"]
        weights = [h5[f"layer/{i}/weight"][()] for i in (1, 2, 3)]
    for w in weights:  # slayer's 8-bit format: even integers in [-256, 254]
        assert np.all(w % 2 == 0) and w.min() >= -256 and w.max() <= 254
    meta = read_metadata(exported.path)
    assert meta.sigma_delta_model == "chip" == meta.report["sigma_delta_model"]  # the default, recorded
    assert meta.source_sha256 == "ab" * 32
    assert meta.codec.steps_per_control == 4 and meta.threshold == 6 / 64 and meta.input_threshold == 6 / 64
    np.testing.assert_allclose(meta.codec.output_scale, exported.scales.output)
    assert meta.report["open_loop_action_error"] and meta.report["layers"][1]["name"] == "dense1"
    net_desc, meta2 = load_astrobee_sdnn(exported.path)
    assert meta2.codec.input_gain == meta.codec.input_gain and net_desc.n_in == 12


def test_rescaling_preserves_the_float_function(actor, calibration_obs):
    weights, biases = actor_parameters(actor)
    scales = choose_scales(weights, biases, calibration_obs)
    assert scales.input_gain != 1.0 and any(abs(s - 1.0) > 0.05 for s in scales.hidden)
    with torch.no_grad():
        reference = actor(torch.as_tensor(calibration_obs, dtype=torch.float32)).double().numpy()
    err = np.abs(scaled_float_actions(weights, biases, scales, calibration_obs) - reference)
    assert err.max() < 1e-4 * max(1.0, np.abs(reference).max())


def test_rescaled_limits_hold_on_calibration_data(exported):
    report = exported.meta.report
    for layer in report["layers"]:
        assert layer["peak_state"] < 32
        if "max_abs_weight" in layer:
            assert layer["weight_clip_fraction"] == 0.0 and layer["max_abs_weight"] <= 254 / 64
    assert not any("clipped" in w for w in report["warnings"])


def test_threshold_zero_sdnn_equals_the_quantized_float_network(exported, calibration_obs):
    """At threshold 0 the corrected SDNN computes the ANN with the file's integers, up to the 2**-12 message
    floor; lava 0.10.0's stock SigmaDelta drifts away from it (the bug the corrected model fixes)."""
    from neuroflyer.netx.conversion_report import open_loop_actions
    from neuroflyer.netx.rescale import float_layers

    meta = exported.meta
    with h5py.File(exported.path, "r") as h5:
        w = [h5[f"layer/{i}/weight"][()] / 64 for i in (1, 2, 3)]
        b = [h5[f"layer/{i}/bias"][()] / 64 for i in (1, 2)] + [np.zeros(6)]
    u = np.round(calibration_obs * meta.codec.input_gain * 64) / 64
    expected = np.clip(float_layers(w, b, u)[-1] / meta.codec.output_scale + meta.codec.output_bias, -1, 1)
    corrected, _ = open_loop_actions(exported.path, meta, calibration_obs, "corrected", thresholds=(0, 0))
    stock, _ = open_loop_actions(exported.path, meta, calibration_obs, "chip", thresholds=(0, 0))
    assert np.abs(corrected - expected).max() < 0.02
    assert np.abs(stock - expected).max() > 5 * np.abs(corrected - expected).max()


def test_other_activation_is_refused(calibration_obs, tmp_path):
    actor = make_actor()
    actor[1] = nn.Tanh()
    with pytest.raises(NetxError, match="needs a ReLU MLP"):
        convert_actor(actor, calibration_obs, tmp_path / "x.net")


def test_unscaled_weights_that_would_saturate_are_refused(calibration_obs, tmp_path):
    actor = make_actor()
    with torch.no_grad():
        actor[2].weight[0, 0] = 9.0
    with pytest.raises(NetxError, match="layer 2 weights reach 9.000.*would saturate"):
        convert_actor(actor, calibration_obs, tmp_path / "x.net", PLAIN.replace(rescale=False))
    assert not (tmp_path / "x.net").exists()


def test_scale_search_is_no_worse_than_greedy(actor, calibration_obs):
    from neuroflyer.netx.rescale import SdnnTarget, emulated_error, float_layers, quantized_error

    weights, biases = actor_parameters(actor)
    target = SdnnTarget(vth_mant=6, input_vth_mant=6)
    greedy = choose_scales(weights, biases, calibration_obs, search=False)
    searched = choose_scales(weights, biases, calibration_obs, target=target)
    assert emulated_error(weights, biases, searched, calibration_obs, target) <= emulated_error(
        weights, biases, greedy, calibration_obs, target
    )
    truth = np.clip(float_layers(weights, biases, calibration_obs)[-1] + biases[-1], -1, 1)
    by_estimate = choose_scales(weights, biases, calibration_obs)
    assert quantized_error(weights, biases, by_estimate, calibration_obs, truth) <= quantized_error(
        weights, biases, greedy, calibration_obs, truth
    )


def test_in_memory_network_equals_the_file(exported):
    from neuroflyer.netx.network import load_network, sdnn_from_arrays

    with h5py.File(exported.path, "r") as h5:
        w = [h5[f"layer/{i}/weight"][()].astype(int) for i in (1, 2, 3)]
        b = [h5[f"layer/{i}/bias"][()].astype(int) for i in (1, 2)]
    built = sdnn_from_arrays(w, b, vth_mant=6, input_vth_mant=6)
    loaded = load_network(exported.path)
    for x, y in zip(built.layers, loaded.layers, strict=True):
        assert (x.neuron, x.n_in, x.n_out, x.vth, x.weight_exp) == (
            y.neuron,
            y.n_in,
            y.n_out,
            y.vth,
            y.weight_exp,
        )
        for name in ("weight", "bias"):
            a, c = getattr(x, name), getattr(y, name)
            assert (a is None and c is None) or np.array_equal(a, c)
