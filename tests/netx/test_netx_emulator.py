import numpy as np
import pytest
from netx_helpers import needs_pilotnet, write_sdnn

from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.errors import NetxError


@pytest.fixture
def two_neuron_file(tmp_path):
    # Input(2) -> Dense 2->2 (identity, weight 1.0 = 64) -> Output 2->1 (weight 1.0), thresholds 0.
    return write_sdnn(tmp_path / "two.net", [2], [np.eye(2) * 64, np.array([[64.0, 0.0]])])


def test_counts_on_a_hand_built_two_neuron_network(two_neuron_file):
    emu = Emulator.from_file(two_neuron_file)
    x = np.array([[64, 0], [64, 0], [128, 0], [128, 0]])  # input neuron 0 changes at steps 1 and 3
    y = emu.run(x)
    # Two Dense delays: the change at step 1 reaches the output at step 3, the one at step 3 at step 5.
    assert y[:, 0].tolist() == [0, 0, 1 << 18, 1 << 18]
    counts = emu.counts()
    assert counts.names == ["input", "dense1", "output"]
    np.testing.assert_allclose(counts.messages, [2 / 4, 2 / 4, 1.0])  # output: its 1 value every step
    np.testing.assert_allclose(counts.synops, [0.0, 2 * 2 / 4, 2 * 1 / 4])
    np.testing.assert_allclose(counts.dense_macs, [0, 4, 2])


def _upstream_corrected(sigma, act_sent, a_in, bias, vth):
    """lava PR #875's formulation (act = what receivers reconstructed), for one step."""
    sigma = sigma + a_in
    act = np.maximum(sigma + bias, 0)
    delta = act - act_sent
    s_out = np.right_shift(np.where(np.abs(delta) >= vth, delta, 0), 6)
    return sigma, act_sent + (s_out << 6), s_out


def test_corrected_residue_form_equals_upstream_formulation(tmp_path):
    rng = np.random.default_rng(3)
    path = write_sdnn(
        tmp_path / "n.net", [3], [rng.integers(-40, 40, (4, 3)) * 2, np.eye(4)[:2] * 64], vth=(0, 2)
    )
    emu = Emulator.from_file(path, sigma_delta="corrected")
    w1 = emu.net.layers[1]
    sigma, sent = np.zeros(4, np.int64), np.zeros(4, np.int64)
    x = rng.integers(-200, 200, (40, 3))
    msgs = []
    for t in range(40):
        emu.step(x[t][None])
        msgs.append(emu._s_out[3:, 0].copy())
    # Drive the upstream formula with the same Dense inputs (input Delta spikes delayed one step).
    s_in = np.diff(np.vstack([np.zeros((1, 3)), x]), axis=0).astype(np.int64) << 6
    a = np.zeros(4, np.int64)
    for t in range(40):
        sigma, sent, s_out = _upstream_corrected(sigma, sent, a, w1.bias.astype(np.int64), w1.vth)
        assert s_out.tolist() == msgs[t].tolist(), t
        a = (
            (w1.weight.astype(np.int64) @ s_in[t]) >> -w1.weight_exp
            if w1.weight_exp < 0
            else w1.weight @ s_in[t]
        )


def test_batch_rows_are_independent_and_equal_batch_one(exported):
    rng = np.random.default_rng(1)
    x = rng.integers(-300, 300, (30, 3, 12))
    batched = Emulator.from_file(exported.path, batch=3).run(x)
    for b in range(3):
        single = Emulator.from_file(exported.path).run(x[:, b])
        np.testing.assert_array_equal(batched[:, b], single)


def test_act_holds_the_observation_for_steps_per_control(exported, calibration_obs):
    meta = exported.meta
    emu = Emulator.from_file(exported.path)
    ref = Emulator.from_file(exported.path)
    for obs in calibration_obs[:20]:
        a = emu.act(obs[None])
        x, _ = meta.codec.quantize(obs[None])
        for _ in range(meta.codec.steps_per_control):
            y = ref.step(x)
        np.testing.assert_array_equal(a, meta.codec.decode(y))
    assert emu.act(np.zeros((1, 12))).shape == (1, 6)


@needs_pilotnet
def test_act_needs_metadata():
    from netx_helpers import PILOTNET

    with pytest.raises(NetxError, match="no neuroflyer metadata"):
        Emulator.from_file(PILOTNET).act(np.zeros((1, 2560)))


def test_reset_of_some_rows_restarts_only_those_robots(exported):
    rng = np.random.default_rng(4)
    x = rng.integers(-300, 300, (12, 2, 12))
    emu = Emulator.from_file(exported.path, batch=2)
    emu.run(x[:6])
    emu.reset(rows=[1])
    out = emu.run(x[6:])
    fresh = Emulator.from_file(exported.path).run(x[6:, 1])
    continued = Emulator.from_file(exported.path).run(x[:, 0])[6:]
    np.testing.assert_array_equal(out[:, 1], fresh)
    np.testing.assert_array_equal(out[:, 0], continued)


def test_event_driven_small_batch_equals_dense_large_batch(exported, calibration_obs):
    """Batch 1 skips silent steps and gathers only sending rows; batch 16 does full matmuls: same integers."""
    meta = exported.meta
    x, _ = meta.codec.quantize(np.repeat(calibration_obs[:60], 6, axis=0))
    single = Emulator.from_file(exported.path)
    wide = Emulator.from_file(exported.path, batch=16)
    assert single._sparse and not wide._sparse
    out_single = single.run(x)
    out_wide = wide.run(np.repeat(x[:, None, :], 16, axis=1))
    np.testing.assert_array_equal(out_wide[:, 5], out_single)
    np.testing.assert_allclose(single.counts().messages, wide.counts().messages)


@pytest.mark.parametrize("batch", [1, 40], ids=["event-driven", "screened-batch"])
def test_limit_counters_fire_on_a_hand_built_case(tmp_path, batch):
    """Input(1) -> Dense(1.0) -> Output(1.0), threshold 0: a_in 600 sends a 38,400 message (beyond 16 bits)
    through both spiking layers; a_in 3000 is beyond the input's 12 bits and drives every state beyond 24 bits,
    where it stays while the input is held (the emulator's no-op steps count it again)."""
    path = write_sdnn(tmp_path / "one.net", [1], [np.array([[64.0]]), np.array([[64.0]])])
    emu = Emulator.from_file(path, batch=batch)
    x = np.array([600, 600, 600, 3000, 3000, 3000, 3000, 3000])
    xb = np.zeros((len(x), batch, 1), np.int64)
    xb[:, : batch - batch // 2, 0] = x[:, None]  # the other half of the robots stays far inside the limits
    xb[:, batch - batch // 2 :, 0] = x[:, None] // 100
    y = emu.run(xb)
    assert y[-1, 0, 0] == 3000 << 12, "counted, never changed: the emulator computes what Lava's CPU does"
    v = emu.limit_violations()
    assert v.names == ["input", "dense1", "output"]
    # input: messages at t1 and t4; a_in beyond 12 bits at t4..t8. dense1: messages at t2 and t5; sigma and
    # act beyond 24 bits at t5..t8. output: sigma beyond 24 bits at t6..t8.
    assert v.messages[:, 0].tolist() == [2, 2, 0]
    assert v.states[:, 0].tolist() == [5, 8, 3]
    assert v.total()[0] == 20 and (batch == 1 or v.total()[-1] == 0)
    counts = v.robot(0)
    assert counts["limit_violations"] == 20
    assert counts["limit_violations_by_layer"]["dense1"] == {"messages_16bit": 2, "states_24bit": 8}
    emu.reset(rows=[0])
    assert emu.limit_violations().total()[0] == 0
