"""The export's precision levers on the synthetic actor: per-layer thresholds, the start-up ramp, the output-bias
trim, saturation before the gain and per-neuron scales."""

import numpy as np
import pytest
import torch

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.actor_layout import actor_parameters
from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.neuron_scales import neuron_scales
from neuroflyer.netx.output_bias import TRIM_CONTROL_STEPS
from neuroflyer.netx.recipe import PLAIN
from neuroflyer.netx.rescale import scaled_float_actions

LEVERS = PLAIN.replace(
    threshold=0.1,
    layer_thresholds=(3 / 64, 5 / 64),
    input_threshold=0.0,
    ramp_steps=8,
    output_trim=True,
    obs_limit=2.0,
    neuron_scales=True,
    sigma_delta="chip",
)


@pytest.fixture(scope="module")
def levered(tmp_path_factory, actor, calibration_obs):
    path = tmp_path_factory.mktemp("levers") / "levers.net"
    return convert_actor(actor, calibration_obs, path, LEVERS)


def test_per_layer_thresholds_and_ramp_are_in_the_file(levered):
    emu = Emulator.from_file(levered.path, sigma_delta="chip")
    assert [layer.vth_mant for layer in emu.net.layers] == [0, 3, 5, 0]
    assert levered.meta.hidden_thresholds == (3 / 64, 5 / 64)
    assert levered.meta.codec.ramp_steps == 8 and levered.meta.chip_unverified == ""
    assert levered.meta.codec.input_gain == pytest.approx(fp.INPUT_INT_LIMIT / (fp.WEIGHT_SCALE * 2.0))


def test_the_emulator_ramps_the_first_observation(levered):
    ref = Emulator.from_file(levered.path, sigma_delta="chip")
    obs = np.full((1, 12), 0.5)
    codec = levered.meta.codec
    k = codec.steps_per_control
    expected = []
    for t in range(1, 3 * k + 1):  # the ramp (8 Lava steps) and a control step after it
        x, _ = codec.quantize(obs, min(1.0, t / 8))
        expected.append(ref.step(x))
    emu = Emulator.from_file(levered.path, sigma_delta="chip")
    actions = [emu.act(obs) for _ in range(3)]
    for c in range(3):
        np.testing.assert_array_equal(actions[c], codec.decode(expected[(c + 1) * k - 1]))
    emu.reset(rows=[0])  # a robot restarted alone ramps again
    np.testing.assert_array_equal(emu.act(obs), actions[0])


def test_a_prerolled_ramp_comes_before_the_first_control_step(tmp_path, actor, calibration_obs):
    import dataclasses

    net = convert_actor(
        actor, calibration_obs, tmp_path / "pre.net", dataclasses.replace(LEVERS, preroll=True)
    )
    codec = net.meta.codec
    assert codec.preroll and codec.ramp_steps == 8
    k, obs = codec.steps_per_control, np.full((2, 12), 0.5)
    ref = Emulator.from_file(net.path, batch=2, sigma_delta="chip")
    d = codec.dither * codec.dither_signs
    offsets = [d] * (8 + k) + [-d] * k
    outputs = [ref.step(codec.quantize(obs + d, min(1.0, t / 8))[0]) for t, d in enumerate(offsets, start=1)]
    emu = Emulator.from_file(net.path, batch=2, sigma_delta="chip")
    first, second = emu.act(obs), emu.act(obs)  # 8 + K Lava steps, then K
    np.testing.assert_array_equal(first, codec.decode(outputs[8 + k - 1]))
    np.testing.assert_array_equal(second, codec.decode(outputs[8 + 2 * k - 1]))
    emu.reset(rows=[0])  # one robot cannot pre-roll while the other flies on
    with pytest.raises(NetxError, match="pre-rolled"):
        emu.act(obs)


def test_the_trim_makes_the_steady_action_at_the_goal_the_anns(levered, actor):
    emu = Emulator.from_file(levered.path, sigma_delta="chip")
    zero = np.zeros((1, 12))
    for _ in range(60):
        emu.act(zero)
    y = fp.output_to_float(emu.step(levered.meta.codec.quantize(zero)[0]))
    sdnn = y / levered.meta.codec.output_scale + levered.meta.codec.output_bias
    with torch.no_grad():
        ann = actor(torch.zeros(1, 12)).double().numpy()
    np.testing.assert_allclose(sdnn, ann, atol=1e-9)


def test_with_the_dither_the_trim_centres_the_two_phases_on_the_anns_action(tmp_path, actor, calibration_obs):
    import dataclasses

    conv = convert_actor(
        actor, calibration_obs, tmp_path / "dither.net", dataclasses.replace(LEVERS, dither=0.01)
    )
    assert conv.meta.codec.dither == 0.01
    emu = Emulator.from_file(conv.path, sigma_delta="chip")
    zero = np.zeros((1, 12))
    for _ in range(TRIM_CONTROL_STEPS):
        emu.act(zero)
    phases = []
    for _ in range(2):
        inputs = list(emu.control_inputs(zero))
        assert all(np.array_equal(x, inputs[0]) for x in inputs)  # held for the K steps of a control step
        phases.append((inputs[0], fp.output_to_float([emu.step(x) for x in inputs][-1])))
    assert not np.array_equal(phases[0][0], phases[1][0])  # the dither flipped
    sdnn = (
        np.mean([y for _, y in phases], axis=0) / conv.meta.codec.output_scale + conv.meta.codec.output_bias
    )
    with torch.no_grad():
        ann = actor(torch.zeros(1, 12)).double().numpy()
    np.testing.assert_allclose(sdnn, ann, atol=1e-9)


def test_neuron_scales_keep_the_function_and_the_limits(actor, calibration_obs):
    w, b = actor_parameters(actor)
    scales = neuron_scales(w, b, calibration_obs, 4.0, state_target=24.0)
    assert all(s.shape == (64,) for s in scales.hidden) and np.ptp(scales.hidden[0]) > 0
    float_actions = scaled_float_actions(w, b, scales, calibration_obs)
    with torch.no_grad():
        ann = actor(torch.as_tensor(calibration_obs, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(float_actions, ann, atol=1e-4)


def test_a_gain_below_the_limits_own_saturates_on_the_host(tmp_path, actor, calibration_obs):
    import dataclasses

    cfg = dataclasses.replace(LEVERS, obs_limit=1.0, input_gain=8.0, ramp_steps=0)
    conv = convert_actor(actor, calibration_obs, tmp_path / "host.net", cfg)
    assert (
        conv.meta.codec.input_gain == 8.0 and conv.meta.codec.obs_limit == 1.0
    )  # the gain's own point would be 4.0
    emu = Emulator.from_file(conv.path, sigma_delta="chip")
    far, at_limit = np.full((1, 12), 3.0), np.full((1, 12), 1.0)
    np.testing.assert_array_equal(
        emu.act(far), Emulator.from_file(conv.path, sigma_delta="chip").act(at_limit)
    )
    assert emu.saturated == 12
    # The hidden scales were calibrated on what the host feeds: the same as on the observations clipped first.
    clipped = convert_actor(
        actor,
        np.clip(calibration_obs, -1.0, 1.0),
        tmp_path / "clipped.net",
        dataclasses.replace(cfg, obs_limit=None),
    )
    np.testing.assert_array_equal(conv.meta.codec.output_scale, clipped.meta.codec.output_scale)


def test_bad_lever_values_are_refused():
    for bad in ({"ramp_steps": -1}, {"obs_limit": 0.0}, {"steps_per_control": 0}, {"dither": -1.0}):
        with pytest.raises(NetxError):
            PLAIN.replace(**bad).check()
    with pytest.raises(NetxError, match="one per hidden layer"):
        PLAIN.replace(layer_thresholds=(0.1,)).hidden_thresholds(2)


def test_neuron_scales_bound_every_step_of_the_start_up_ramp(actor, calibration_obs):
    """Each ramp step carries h(k x0 / R) - h((k - 1) x0 / R), the first one the whole bias: a bound of
    h.max / R alone (what is left without the episodes) lets the first step through too large."""
    from neuroflyer.netx.rescale import apply_scales, float_layers

    w, b = actor_parameters(actor)
    ramp, gain, target, episode = 4, 4.0, 1.0, 300
    x0 = calibration_obs[::episode] * gain

    def largest_start_up_change(scales):
        sw, sb = apply_scales(w, b, scales)
        prev, worst = [0.0, 0.0], 0.0
        for k in range(1, ramp + 1):
            hs = [np.maximum(z, 0.0) for z in float_layers(sw, [*sb, np.zeros(6)], x0 * k / ramp)[:-1]]
            worst = max(worst, *(np.abs(h - p).max() for h, p in zip(hs, prev, strict=True)))
            prev = hs
        return worst

    kw = dict(state_target=1e9, message_target=target, startup_steps=ramp)
    exact = neuron_scales(w, b, calibration_obs, gain, episode_length=episode, **kw)
    assert largest_start_up_change(exact) <= target * (1 + 1e-9)
    assert largest_start_up_change(neuron_scales(w, b, calibration_obs, gain, **kw)) > target
