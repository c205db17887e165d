"""Each fault model changes exactly what it claims; schedules are seeded; the mitigations do their job."""

import numpy as np
import pytest

from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx import faults as F
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.emulator_faults import FaultyEmulator
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.fault_controller import GUARD_MAX_CHANGE, FaultController, Mitigations
from neuroflyer.netx.network import load_network


@pytest.fixture(scope="module")
def net():
    return load_network(DEFAULT_NET, first_layer=1)  # the chip's graph: 12 -> 64 -> 64 -> 6


def inputs(n=40, seed=0):
    return np.random.default_rng(seed).integers(-3000, 3000, (n, 1, 12)).astype(np.int32)


def one(step, kind, layer, index, bit=0, value=0.0):
    return F.Schedule(F.events(step, F.KINDS.index(kind), layer, index, bit, value), 100)


def snapshot(emu):
    return {
        "w": [d.weight.copy() for d in emu.dense],
        "vth": emu._vth.copy(),
        "act": emu._act.copy(),
        "sigma": emu._sigma.copy(),
        "r": emu._r.copy(),
    }


def differing_bits(a, b, width):
    mask = (1 << width) - 1
    return bin((int(a) & mask) ^ (int(b) & mask)).count("1")


def test_word_flips_change_one_bit():
    for v in (0, 5, -5, 123456, -(1 << 23), (1 << 23) - 1):
        for bit in range(24):
            w = int(F.flip_int(v, bit, 24))
            assert -(1 << 23) <= w < 1 << 23 and differing_bits(v, w, 24) == 1
    x = np.float32(0.5)
    assert F.flip_float32(x, 30) == np.float32(2.0**127)  # the exponent's top bit: the classic failure
    assert F.flip_float32(x, 31) == -x
    # A Lava weight of -144 = -18 << 3: its word 0xEE loses the sign bit, 0x6E = 110.
    assert F.flip_weight(-144, 7, 3) == 110 << 3 and F.flip_weight(-144, 0, 3) == -17 << 3


def test_the_schedule_is_seeded_and_sorted(net):
    specs = [F.FaultSpec("state", 10), F.FaultSpec("weight", 5), F.FaultSpec("drop", 0.01)]
    a = F.schedule(specs, net, 1, 100000, 808, 20.0)
    b = F.schedule(specs, net, 1, 100000, 808, 20.0)
    c = F.schedule(specs, net, 1, 100001, 808, 20.0)
    assert np.array_equal(a.events, b.events) and not np.array_equal(a.events, c.events)
    assert (np.diff(a.events["step"]) >= 0).all() and a.events["step"].min() >= 1
    assert a.events["step"].max() <= 808
    flips = a.events[np.isin(a.events["kind"], [F.ACT, F.SIGMA_KIND])]
    assert flips.size == 10 and (flips["bit"] < 24).all()
    assert a.kind("weight").size == 5 and (a.kind("weight")["bit"] < 8).all()
    many = F.schedule([F.FaultSpec("state", 400)], net, 1, 2, 808, 20.0).events
    n_act = np.count_nonzero(many["kind"] == F.ACT)
    assert 0.35 < n_act / 400 < 0.62  # 128 act words against 134 sigma words, each word equally likely
    assert set(many["layer"][many["kind"] == F.SIGMA_KIND]) == {0, 1, 2}  # the output Sigma's too


def test_a_rate_per_bit_hour_is_a_poisson_count(net):
    bits = 8 * sum(d.weight.size for d in net.layers)
    rate = 50 / (bits * 20.0 / 3600)  # 50 flips expected per 20 s episode
    counts = [
        F.schedule([F.FaultSpec("weight", rate, per_bit_hour=True)], net, 0, e, 808, 20.0).events.size
        for e in range(200)
    ]
    assert abs(np.mean(counts) - 50) < 4 * np.sqrt(50 / 200) and np.std(counts) > 3


def test_a_weight_flip_needs_8_bit_words(net):
    layer = net.layers[0]
    odd = type(layer)(**{**vars(layer), "weight": layer.weight + 1})
    with pytest.raises(NetxError, match="8-bit"):
        F.weight_shift(odd)
    for layer in net.layers:  # slayer's words: weight = m << (1 - weight_exp), m in 8 bits
        u = F.weight_shift(layer)
        m = np.asarray(layer.weight, np.int64) >> u
        assert (
            u == 1 - layer.weight_exp
            and np.array_equal(m << u, layer.weight)
            and -128 <= m.min() < m.max() < 128
        )


def test_bad_specs_are_refused():
    for kind, rate, extra in (("meteor", 1, {}), ("drop", 2.0, {}), ("dead", 0.1, {"per_bit_hour": True})):
        with pytest.raises(NetxError):
            F.FaultSpec(kind, rate, **extra)


def test_a_weight_flip_changes_one_bit_of_one_weight_and_nothing_else(net):
    emu = FaultyEmulator(net)
    for x in inputs(5):
        emu.step(x)
    before = snapshot(emu)
    emu._apply(one(1, "weight", 1, 200, bit=6).events[0])
    after = snapshot(emu)
    changed = [np.argwhere(a != b) for a, b in zip(after["w"], before["w"], strict=True)]
    assert [len(c) for c in changed] == [0, 1, 0]
    row, col = changed[1][0]
    assert (row, col) == divmod(200, 64)
    shift = F.weight_shift(emu.dense[1])
    assert differing_bits(after["w"][1][row, col] >> shift, before["w"][1][row, col] >> shift, 8) == 1
    for key in ("vth", "act", "sigma", "r"):
        assert np.array_equal(after[key], before[key])
    # The Dense stage computes with the new weight: the next step differs from a clean twin's.
    clean = FaultyEmulator(net)
    for x in inputs(5):
        clean.step(x)
    for x in inputs(5, seed=3):  # the Dense sends a step later, and only what the source neuron sent
        emu.step(x), clean.step(x)
    assert not np.array_equal(emu._sigma[64 + row], clean._sigma[64 + row])
    emu.rewrite()  # the weight scrub puts the file's weights back
    assert all(np.array_equal(a, b) for a, b in zip(snapshot(emu)["w"], before["w"], strict=True))


def test_a_threshold_flip_changes_one_bit_of_one_threshold(net):
    emu = FaultyEmulator(net)
    before = snapshot(emu)
    emu._apply(one(1, "threshold", 0, 9, bit=20).events[0])
    after = snapshot(emu)
    rows = np.argwhere(after["vth"] != before["vth"])
    assert rows.tolist() == [[9, 0]]
    assert differing_bits(after["vth"][9, 0], before["vth"][9, 0], 24) == 1
    assert all(np.array_equal(a, b) for a, b in zip(after["w"], before["w"], strict=True))
    emu.rewrite()
    assert np.array_equal(emu._vth, before["vth"])


@pytest.mark.parametrize("kind", ["act", "sigma"])
def test_a_state_flip_changes_one_bit_of_one_word(net, kind):
    emu = FaultyEmulator(net)
    for x in inputs(8):
        emu.step(x)
    before = snapshot(emu)
    layer, index, bit = 1, 17, 21
    emu._apply(one(1, kind, layer, index, bit).events[0])
    after = snapshot(emu)
    row = 64 + index  # layer 1's rows follow layer 0's 64
    changed = np.argwhere(after[kind] != before[kind]).tolist()
    assert changed == [[row, 0]] and differing_bits(after[kind][row, 0], before[kind][row, 0], 24) == 1
    other = "sigma" if kind == "act" else "act"
    assert np.array_equal(after[other], before[other])
    residue = lambda s: s["r"].astype(np.int64) + s["act"]  # noqa: E731 (Lava's residue Var)
    assert np.array_equal(residue(after), residue(before)), "an act upset leaves the residue as it is"


def sent_rows(emu, xs):
    """Each step's messages after the faults (the Dense stage's input)."""
    out = []
    for x in xs:
        emu.step(x)
        out.append(emu._s_out[:, 0].copy())
    return np.array(out)


def test_a_dead_neuron_sends_nothing_and_a_core_silences_a_block(net):
    xs = inputs(40)
    clean = sent_rows(FaultyEmulator(net), xs)
    emu = FaultyEmulator(net)
    emu.start(one(1, "dead", 0, 5))
    dead = sent_rows(emu, xs)
    assert clean[:, 5].any() and not dead[:, 5].any()
    others = np.arange(64) != 5  # layer 0's other neurons see only the input; layer 1 hears the silence
    assert np.array_equal(dead[:, :64][:, others], clean[:, :64][:, others])
    assert not np.array_equal(dead[:, 64:], clean[:, 64:])
    core = F.schedule([F.FaultSpec("core", 16)], net, 0, 1, 40, 4.0)
    ev = core.kind("dead")
    assert ev.size == 16 and len(set(ev["layer"])) == 1 and np.array_equal(np.diff(ev["index"]), np.ones(15))
    emu.start(core)
    rows = emu._spk_row[int(ev["layer"][0])] + ev["index"]
    assert not sent_rows(emu, xs)[:, rows].any()


def test_a_stuck_neuron_holds_its_activation(net):
    emu = FaultyEmulator(net)
    emu.start(one(1, "stuck", 1, 3, value=0.75))
    row = 64 + 3
    for x in inputs(20):
        emu.step(x)
        assert emu._act[row, 0] == round(0.75 * 2**18)


def test_lost_messages_drop_the_stated_fraction(net):
    p, steps = 0.05, 2000
    sch = F.schedule([F.FaultSpec("drop", p)], net, 3, 4, steps, 200.0)
    senders = 12 + 64 + 64
    n = sch.events.size
    assert abs(n / (steps * senders) - p) < 4 * np.sqrt(p * (1 - p) / (steps * senders))
    # Every message is lost at rate 1: no Dense receives anything, and the output never moves.
    emu = FaultyEmulator(net)
    emu.start(F.schedule([F.FaultSpec("drop", 1.0)], net, 0, 0, 30, 3.0))
    assert not np.stack([emu.step(x) for x in inputs(30)]).any() and emu.synops == 0
    # Exactly the scheduled messages are the ones lost: a step with one drop differs from a clean twin's
    # messages in that row alone.
    xs = inputs(10)
    clean = sent_rows(FaultyEmulator(net), xs)
    emu.start(one(4, "drop", 0, int(np.nonzero(clean[3, :64])[0][0])))
    lossy = sent_rows(emu, xs)
    diff = np.argwhere(lossy[:4] != clean[:4])
    assert diff.tolist() == [[3, int(np.nonzero(clean[3, :64])[0][0])]]


def test_no_schedule_is_the_plain_emulator(net):
    xs = inputs(60)
    plain, faulty = Emulator(net, counting=False, check_limits=False), FaultyEmulator(net)
    assert np.array_equal(np.stack([plain.step(x) for x in xs]), np.stack([faulty.step(x) for x in xs]))


# ------------------------------------------------------------------------------------------------ mitigations
def obs_sequence(n=30):
    rng = np.random.default_rng(5)
    return [rng.normal(scale=0.5, size=(1, 12)) for _ in range(n)]


def flown(controller, obs):
    controller.reset()
    return np.array([controller(o)[0] for o in obs])


def test_a_state_scrub_clears_an_upset():
    obs = obs_sequence()
    scrub = Mitigations(state_scrub_steps=10)
    clean = FaultController(DEFAULT_NET, [1], [], mitigations=scrub)
    upset = FaultController(DEFAULT_NET, [1], [], mitigations=scrub)
    upset.schedule_of = lambda seed: one(20, "sigma", 1, 30, bit=22)  # in control step 3 (P = 8, K = 4)
    a, b = flown(clean, obs), flown(upset, obs)
    assert np.array_equal(a[:3], b[:3]) and not np.allclose(a[3:10], b[3:10])
    assert np.array_equal(a[10:], b[10:]), "from the scrub on, the upset is gone"
    unscrubbed = FaultController(DEFAULT_NET, [1], [])
    unscrubbed.schedule_of = upset.schedule_of
    assert not np.allclose(flown(unscrubbed, obs)[10:], a[10:]), "without the scrub it stays"
    assert upset.episode_counts()[0]["lava_steps"] == 8 + 4 * 30 + 2 * 8  # two scrubs, each with its pre-roll
    # The fault clock is the flight's: an upset in control step 12 lands there, after a scrub's pre-roll too.
    late = FaultController(DEFAULT_NET, [1], [], mitigations=scrub)
    late.schedule_of = lambda seed: one(8 + 4 * 12 + 1, "sigma", 1, 30, bit=22)
    c = flown(late, obs)
    assert (
        np.array_equal(c[:12], a[:12])
        and not np.allclose(c[12:20], a[12:20])
        and np.array_equal(c[20:], a[20:])
    )


def test_the_output_guard_holds_a_wild_action_and_resets_after_a_run():
    obs = [np.full((1, 12), 0.05)] * 20
    guard = Mitigations(guard=True, guard_reset_after=3)
    wild = FaultController(DEFAULT_NET, [1], [], mitigations=guard)
    # The output Sigma's sign bit: the action jumps to the far end of its range and stays there.
    wild.schedule_of = lambda seed: one(8 + 4 * 5 + 1, "sigma", 2, 0, bit=23)
    unguarded = FaultController(DEFAULT_NET, [1], [])
    unguarded.schedule_of = wild.schedule_of
    free, held = flown(unguarded, obs), flown(wild, obs)
    assert np.abs(free[5] - free[4]).max() > GUARD_MAX_CHANGE
    assert np.array_equal(held[5], held[4]) and np.array_equal(held[7], held[4])
    counts = wild.episode_counts()[0]
    assert counts["held_actions"] >= 3 and counts["state_scrubs"] >= 1
    assert np.abs(held[9:] - free[9:]).max() > 0.5, "the reset cleared the upset; unguarded it stays"
    assert GUARD_MAX_CHANGE == pytest.approx(1 - np.exp(-0.1 / 0.07))


def test_the_guard_holds_nothing_in_a_clean_flight():
    obs = [np.full((1, 12), 0.3) * np.cos(0.05 * t) for t in range(40)]  # a smooth flight's observations
    plain = FaultController(DEFAULT_NET, [1], [])
    guarded = FaultController(DEFAULT_NET, [1], [], mitigations=Mitigations(guard=True))
    assert np.array_equal(flown(plain, obs), flown(guarded, obs))
    assert guarded.episode_counts()[0]["held_actions"] == 0


def test_compensation_gives_a_dead_neuron_s_mean_share_back(net):
    from neuroflyer.netx.fault_compensation import compensation

    emu = FaultyEmulator(net)
    means = np.zeros(128)
    means[5], means[64 + 7] = 3 * 2**18, 2**18  # layer 0's neuron 5 and layer 1's neuron 7
    events = np.concatenate(
        [F.events(1, F.DEAD, 0, 5), F.events(1, F.STUCK, 1, 7, 0, 0.25), F.events(1, F.DEAD, 1, 9)]
    )
    bias, y = compensation(emu, F.Schedule(events, 10), means)
    (w1, e1), (w2, e2) = ((net.layers[i].weight, 2.0 ** net.layers[i].weight_exp) for i in (1, 2))
    assert np.array_equal(bias[:64], np.zeros(64))
    assert np.array_equal(bias[64:], np.rint(w1[:, 5] * 3 * 2**18 / 64 * e1))
    assert np.array_equal(y, np.rint(w2[:, 7] * 0.75 * 2**18 / 64 * e2)), "a stuck one: mean - held value"
    emu.start(F.Schedule(events, 10))
    emu.add_bias(bias)
    assert np.array_equal(emu._bias[64:, 0] - emu._file_bias[64:, 0], bias[64:])
    emu.start(None)
    assert np.array_equal(emu._bias, emu._file_bias), "a new episode starts from the file's biases"
