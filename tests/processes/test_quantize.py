"""The quantize adapter against the host codec (``netx.host``), the equations written out, and a numpy Delta
encoder."""

import numpy as np
from lava.magma.core.run_conditions import RunSteps
from lava.proc.io import sink, source

from neuroflyer.netx.dither import DITHER_SIGNS
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.run_config import sim_config
from neuroflyer.processes.quantize.process import Quantize

GAIN = 3.0
VTH = 6 << 12
LIMIT = 1.5
"""The host's saturation, below the input neuron's own point at ``GAIN`` (10.7)."""
DITHER = 0.05
"""The host's dither, flipping every 2 Lava steps here (K = 2)."""


def codec(**settings) -> HostCodec:
    """A codec at ``GAIN`` with ``settings``; the output side is not used here."""
    return HostCodec(input_gain=GAIN, output_scale=np.ones(6), output_bias=np.zeros(6), **settings)


def offsets(control_steps: np.ndarray) -> np.ndarray:
    """+-DITHER * DITHER_SIGNS, the sign flipping every control step (the equation written out)."""
    return DITHER * np.where(control_steps % 2, -1.0, 1.0)[:, None] * DITHER_SIGNS


def test_quantize_and_delta_encode():
    steps = 12
    rng = np.random.default_rng(1)
    # Mostly small, slowly changing inputs (so the Delta threshold matters), and some beyond the input limit.
    obs = np.cumsum(rng.normal(scale=0.02, size=(steps, 12)), axis=0)
    obs[3, 2], obs[7, 5] = 15.0, -40.0
    src = source.RingBuffer(data=obs.T.copy())
    plain = Quantize(codec=codec(), shape=(12,))
    delta = Quantize(codec=codec(), shape=(12,), delta_encode=True, vth=VTH)
    limited = Quantize(codec=codec(obs_limit=LIMIT), shape=(12,))
    dithered = Quantize(
        codec=codec(dither=DITHER, dither_signs=DITHER_SIGNS, steps_per_control=2), shape=(12,)
    )
    out_plain = sink.RingBuffer(shape=(12,), buffer=steps)
    out_delta = sink.RingBuffer(shape=(12,), buffer=steps)
    out_limited = sink.RingBuffer(shape=(12,), buffer=steps)
    out_dithered = sink.RingBuffer(shape=(12,), buffer=steps)
    pairs = ((plain, out_plain), (delta, out_delta), (limited, out_limited), (dithered, out_dithered))
    for proc, out in pairs:
        src.s_out.connect(proc.inp)
        proc.out.connect(out.a_in)
    extra = {source.RingBuffer: source.PySendModelFloat, sink.RingBuffer: sink.PyReceiveModelFixed}
    try:
        src.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(extra=extra))
        got_plain, got_delta = out_plain.data.get().T, out_delta.data.get().T
        got_limited, limited_saturated = out_limited.data.get().T, int(limited.saturated.get()[0])
        got_dithered = out_dithered.data.get().T
        saturated = int(plain.saturated.get()[0])
        messages_saturated = [int(p.messages_saturated.get()[0]) for p in (plain, delta)]
    finally:
        src.stop()

    q = np.clip(np.rint(obs * GAIN * 64), -2047, 2047)
    n_sat = int((np.abs(np.rint(obs * GAIN * 64)) > 2047).sum())
    assert np.array_equal(got_plain, q), f"{np.flatnonzero(got_plain != q)=}"
    assert saturated == n_sat == 2, f"{saturated=} {n_sat=}"
    # The host's saturation: |obs| clipped at LIMIT before the gain, each clipped entry counted.
    q_lim = np.rint(np.clip(obs, -LIMIT, LIMIT) * GAIN * 64)
    n_lim = int((np.abs(obs) > LIMIT).sum())
    assert np.array_equal(got_limited, q_lim) and limited_saturated == n_lim
    assert np.abs(q_lim).max() == round(LIMIT * GAIN * 64) and n_lim == int((np.abs(obs) > LIMIT).sum()) >= 2
    # The host's dither: +-DITHER * DITHER_SIGNS, the sign flipping every control step of 2 Lava steps.
    dithered_q = np.clip(np.rint((obs + offsets(np.arange(steps) // 2)) * GAIN * 64), -2047, 2047)
    assert np.array_equal(got_dithered, dithered_q)
    assert np.array_equal(
        got_dithered,
        codec(dither=DITHER, dither_signs=DITHER_SIGNS, steps_per_control=2).encode(
            obs, np.arange(1, steps + 1)
        )[0],
    )
    assert not np.array_equal(got_dithered, q)

    # lava 0.10.0's PyDeltaModelFixed, written out, with messages saturated at 16 bits and the rest kept.
    act = np.zeros(12, np.int64)
    residue = np.zeros(12, np.int64)
    expected, n_clipped = [], 0
    for x in q.astype(np.int64):
        a = x << 12
        d = a - act + residue
        s = np.where(np.abs(d) >= VTH, d, 0)
        m = np.clip(s >> 6, -(1 << 15), (1 << 15) - 1)
        n_clipped += int(np.count_nonzero(m != s >> 6))
        residue, act = d - s + ((s >> 6) - m) * 64, a
        expected.append(m)
    expected = np.array(expected)
    assert np.array_equal(got_delta, expected), f"{np.argwhere(got_delta != expected)=}"
    assert (expected == 0).any() and (expected != 0).any(), "the threshold should both pass and hold changes"
    # The jumps to +-INPUT_INT_LIMIT need messages beyond 16 bits: saturated, counted, and sent on later steps.
    assert messages_saturated == [0, n_clipped] and n_clipped >= 2, messages_saturated
    assert got_delta.max() == (1 << 15) - 1 and got_delta.min() == -(1 << 15)


def test_the_ramp_follows_the_saturation_and_the_pre_roll_is_control_step_0():
    k, ramp, pre, steps = 2, 4, 4, 10
    obs = np.tile(np.linspace(-3.0, 3.0, 12), (steps, 1))  # beyond LIMIT at both ends
    src = source.RingBuffer(data=obs.T.copy())
    host = codec(
        obs_limit=LIMIT,
        dither=DITHER,
        dither_signs=DITHER_SIGNS,
        steps_per_control=k,
        ramp_steps=ramp,
        preroll=True,
    )
    assert host.clock.preroll_steps == pre
    proc = Quantize(codec=host, shape=(12,))
    out = sink.RingBuffer(shape=(12,), buffer=steps)
    src.s_out.connect(proc.inp)
    proc.out.connect(out.a_in)
    extra = {source.RingBuffer: source.PySendModelFloat, sink.RingBuffer: sink.PyReceiveModelFixed}
    try:
        src.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(extra=extra))
        got = out.data.get().T
    finally:
        src.stop()
    t = np.arange(1, steps + 1)
    control = np.maximum(t - 1 - pre, 0) // k  # the pre-roll's steps belong to control step 0
    f = np.minimum(1.0, t / ramp)[:, None]
    x = np.clip(obs + offsets(control), -LIMIT, LIMIT) * f
    np.testing.assert_array_equal(got, np.rint(x * GAIN * 64))
    np.testing.assert_array_equal(got, host.encode(obs, t)[0])
    # The first step carries a quarter of the saturated observation, not of the raw one.
    assert np.abs(got[0]).max() == round(LIMIT * GAIN * 64 / ramp)


def test_a_held_observation_encodes_as_the_codec_does_at_every_step():
    """The model reuses an unchanged encoding and skips a silent Delta step; both must leave every message and
    count as the codec computes them step by step (held for K steps, with a dither, a ramp and saturation)."""
    k, steps = 4, 28
    rng = np.random.default_rng(4)
    held = np.cumsum(rng.normal(scale=0.05, size=(steps // k, 12)), axis=0)
    held[2, 3], held[4, 0] = 12.0, -12.0  # saturated at the 12-bit input, and messages beyond 16 bits
    obs = np.repeat(held, k, axis=0)
    host = codec(dither=DITHER, dither_signs=DITHER_SIGNS, steps_per_control=k, ramp_steps=6)
    src = source.RingBuffer(data=obs.T.copy())
    plain = Quantize(codec=host, shape=(12,))
    delta = Quantize(codec=host, shape=(12,), delta_encode=True, vth=VTH)
    outs = [sink.RingBuffer(shape=(12,), buffer=steps) for _ in range(2)]
    for proc, out in zip((plain, delta), outs, strict=True):
        src.s_out.connect(proc.inp)
        proc.out.connect(out.a_in)
    extra = {source.RingBuffer: source.PySendModelFloat, sink.RingBuffer: sink.PyReceiveModelFixed}
    try:
        src.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(extra=extra))
        got_plain, got_delta = (out.data.get().T for out in outs)
        counts = [int(p.saturated.get()[0]) for p in (plain, delta)] + [
            int(delta.messages_saturated.get()[0])
        ]
        state = delta.act.get(), delta.residue.get()
    finally:
        src.stop()
    act, residue = np.zeros(12, np.int32), np.zeros(12, np.int32)
    want_q, want_m, n_sat, n_msg = [], [], 0, 0
    for t, x in enumerate(obs, start=1):
        q, n = host.encode(x, t)
        m, act, residue, nm = host.delta_encode(q, act, residue, VTH)
        want_q.append(q)
        want_m.append(m)
        n_sat, n_msg = n_sat + n, n_msg + nm
    np.testing.assert_array_equal(got_plain, np.array(want_q))
    np.testing.assert_array_equal(got_delta, np.array(want_m))
    assert counts == [n_sat, n_sat, n_msg] and n_sat > 0 and n_msg > 0, counts
    np.testing.assert_array_equal(state[0], act)
    np.testing.assert_array_equal(state[1], residue)
    silent = np.all(np.array(want_m)[1:] == 0, axis=1) & np.all(obs[1:] == obs[:-1], axis=1)
    assert silent.any() and (residue != 0).any(), "held silent steps with a residue below the threshold"
