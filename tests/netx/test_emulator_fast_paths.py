"""The emulator's fast paths against the reference paths on random inputs, bit for bit: the event-driven
synapses on the host input path (batch 1), the layer-by-layer synapses at large batch (float32 where the limit
screen's bound makes it exact), the fused matmul in between, the limit screen in pieces against the unscreened
check, the controller's skipped host-encoder calls against the encoder run at every Lava step, and the neuron
update layer by layer on the robots that can change (with the limit screen and synapses it informs) against
the update of every neuron."""

import numpy as np
import pytest

from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.network import load_network
from neuroflyer.netx.validate import load_astrobee_sdnn


def host_messages(rng, steps: int, batch: int) -> np.ndarray:
    """(T, B, 12) graded messages as the host sends them: bursts at some steps for some robots, silence else,
    a few beyond 16 bits (the limit counts must agree too)."""
    x = rng.integers(-(1 << 15), 1 << 15, size=(steps, batch, 12))
    x *= rng.random((steps, batch, 12)) < 0.4
    x *= rng.random((steps, batch, 1)) < 0.5  # robots silent at a step
    x[rng.random(steps) < 0.3] = 0  # whole steps silent
    x[:, :, 0] *= 1 + (rng.random((steps, batch)) < 0.02) * 3
    return x.astype(np.int32)


@pytest.mark.parametrize("batch", [16, 200])
def test_every_synapse_path_gives_the_same_integers(batch):
    rng = np.random.default_rng(batch)
    x = host_messages(rng, 120, batch)
    net = load_network(DEFAULT_NET, first_layer=1)
    wide = Emulator(net, batch=batch)
    assert not wide._sparse
    out = wide.run(x)
    for b in (0, 1, batch // 2, batch - 1):
        single = Emulator(net)
        assert single._sparse, "batch 1 on the host input path is event-driven"
        np.testing.assert_array_equal(single.run(x[:, b]), out[:, b])
        assert np.array_equal(
            single.limit_violations().messages[:, 0], wide.limit_violations().messages[:, b]
        )
        assert np.array_equal(single.limit_violations().states[:, 0], wide.limit_violations().states[:, b])
    assert np.ptp(out) > 1000 and wide.limit_violations().total().sum() > 0
    # The counts are sums over robots: the wide run's equal the single runs' added up.
    singles = [Emulator(net) for _ in range(batch)]
    totals = np.zeros((2, 3), np.int64)
    for b, emu in enumerate(singles):
        emu.run(x[:, b])
        totals += np.stack(emu.activity_totals())
    np.testing.assert_array_equal(np.stack(wide.activity_totals()), totals)


def test_the_layered_path_equals_an_int64_matmul_reference():
    """Batch 200 against Lava's arithmetic written plainly: int64 products, wrapped to int32; with the bound on
    the sources the limit screen gives, with a tighter one, and with none (float32 where exact, float64 else)."""
    rng = np.random.default_rng(3)
    net = load_network(DEFAULT_NET, first_layer=1)
    emu = Emulator(net, batch=200)
    syn = emu._syn
    exact32 = []
    for t in range(90):
        emu.step(host_messages(rng, 1, 200)[0])
        src = emu._src.copy()
        bound = [emu._limits.source_bound, int(np.abs(src).max()), None][t % 3]
        assert emu._limits.source_bound >= np.abs(src).max()
        syn.step(src, src != 0, bound)
        exact32 += [bound is not None and f32[1] * bound < (1 << 24) for f32 in syn._f32]
        for k, layer in enumerate(net.layers):
            want = (layer.weight.astype(np.int64) @ src[syn._src_rows[k]].astype(np.int64)).astype(np.int32)
            if layer.weight_exp:
                want = want << layer.weight_exp if layer.weight_exp > 0 else want >> -layer.weight_exp
            np.testing.assert_array_equal(syn.buf[syn._den_rows[k]], want)
    assert any(exact32) and not all(exact32), "both the float32 and the float64 matmuls must be exercised"


@pytest.mark.parametrize(
    ("scale", "batch"),
    [(0.02, 1), (40.0, 1), (6.0, 8), (1.0, 100)],
    ids=["small", "saturating", "some-robots-saturating", "large-batch"],
)
def test_the_skipped_encoder_calls_change_nothing(scale, batch):
    """The controller against the host encoder run at every Lava step, on random observations; the large ones
    saturate 16-bit messages, where the encoder must run again (for the robots left with something to send)."""
    rng = np.random.default_rng(7)
    obs = rng.normal(scale=scale, size=(40, batch, 12)) * rng.random((1, batch, 1)) ** 3
    fast = EmulatorController.from_file(DEFAULT_NET, batch=batch, input_path="host")
    fast.trace = []
    net, meta = load_astrobee_sdnn(DEFAULT_NET)
    ref = Emulator(load_network(DEFAULT_NET, first_layer=1), batch=batch, meta=meta)
    codec, vth = meta.codec, int(net.layers[0].vth)
    enc = (np.zeros((batch, 12), np.int32), np.zeros((batch, 12), np.int32))
    saturated, messages = 0, []
    for o in obs:
        action = fast(o)
        for q in ref.control_inputs(o):
            message, *enc_state, n = codec.delta_encode(q, *enc, vth)
            enc, saturated = tuple(enc_state), saturated + n
            messages.append(message)
            y = ref.step(message)
        np.testing.assert_array_equal(action, codec.decode(y))
    np.testing.assert_array_equal(np.stack([m for m, _ in fast.trace]), np.stack(messages))
    assert fast.messages_saturated == saturated
    assert (saturated > 0) == (scale >= 1), saturated
    assert np.count_nonzero(np.stack(messages)) > 20, "a silent input would make the comparison vacuous"
    skipped = sum(m is fast._silence for m, _ in fast.trace)
    assert skipped > 0 if scale < 1 else skipped < len(fast.trace), skipped


@pytest.mark.parametrize("sigma_delta", ["chip", "corrected"])
@pytest.mark.parametrize("first_layer", [0, 1], ids=["netx-input", "host-input"])
@pytest.mark.parametrize("batch", [1, 100, 300])
def test_the_layerwise_neuron_update_equals_updating_every_neuron(batch, first_layer, sigma_delta):
    """Held inputs (the network's pipeline leaves most layers idle at most steps), a few robots with bursts
    (they keep some robots of idle layers busy), saturating values, robots reset mid-run: outputs, every state,
    activity and limit counts of the layerwise update against the stacked update of every neuron."""
    rng = np.random.default_rng(batch + first_layer)
    held = np.repeat(host_messages(rng, 40, batch), 4, axis=0)  # each input held 4 steps
    bursts = host_messages(rng, len(held), batch) * (rng.random((len(held), batch, 1)) < 0.03)
    x = np.where(bursts != 0, bursts, held * (np.arange(len(held)) % 4 == 0)[:, None, None])
    if first_layer == 0:
        x = x >> 6  # a Delta layer's a_in: keep its a_in << 12 mostly within 24 bits
    net = load_network(DEFAULT_NET, first_layer=first_layer)
    fast, ref = (Emulator(net, batch=batch, sigma_delta=sigma_delta, track_peaks=True) for _ in range(2))
    assert (fast._layerwise is not None) == (batch > 64)
    ref._layerwise = None
    gathered = []
    if fast._layerwise is not None:
        fire = fast._layerwise._fire_gathered
        fast._layerwise._fire_gathered = lambda *a: gathered.append(a[2].size) or fire(*a)
    for t, xt in enumerate(x):
        if t == 70:
            fast.reset([0, batch - 1])
            ref.reset([0, batch - 1])
        np.testing.assert_array_equal(fast.step(xt), ref.step(xt))
    for name in ("_mon", "_r"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name))
    np.testing.assert_array_equal(np.stack(fast.activity_totals()), np.stack(ref.activity_totals()))
    for kind in ("messages", "states"):
        np.testing.assert_array_equal(
            getattr(fast.limit_violations(), kind), getattr(ref.limit_violations(), kind)
        )
    for kind, peak in fast.peaks().items():
        np.testing.assert_array_equal(peak, ref.peaks()[kind])
    if first_layer == 1:  # messages beyond 16 bits from the host
        assert fast.limit_violations().total().sum() > 0, "the out-of-range paths must be exercised"
    if batch > 64:
        assert gathered and min(gathered) < batch // 4, "the gathered update must be exercised"
