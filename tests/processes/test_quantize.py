"""The quantize adapter against ``fixed_point.quantize_observation`` and a numpy Delta encoder."""

import numpy as np
from lava.magma.core.run_conditions import RunSteps
from lava.proc.io import sink, source

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.dither import dither_offset
from neuroflyer.netx.run_config import sim_config
from neuroflyer.processes.quantize.process import Quantize

GAIN = 3.0
VTH = 6 << 12
LIMIT = 1.5
"""The host's saturation, below the input neuron's own point at ``GAIN`` (10.7)."""
DITHER = 0.05
"""The host's dither, flipping every 2 Lava steps here (K = 2)."""


def test_quantize_and_delta_encode():
    steps = 12
    rng = np.random.default_rng(1)
    # Mostly small, slowly changing inputs (so the Delta threshold matters), and some beyond the input limit.
    obs = np.cumsum(rng.normal(scale=0.02, size=(steps, 12)), axis=0)
    obs[3, 2], obs[7, 5] = 15.0, -40.0
    src = source.RingBuffer(data=obs.T.copy())
    plain = Quantize(shape=(12,), input_gain=GAIN)
    delta = Quantize(shape=(12,), input_gain=GAIN, delta_encode=True, vth=VTH)
    limited = Quantize(shape=(12,), input_gain=GAIN, obs_limit=LIMIT)
    dithered = Quantize(shape=(12,), input_gain=GAIN, dither=DITHER, steps_per_control=2)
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

    q, n_sat = fp.quantize_observation(obs, input_gain=GAIN)
    assert np.array_equal(got_plain, q), f"{np.flatnonzero(got_plain != q)=}"
    assert saturated == n_sat == 2, f"{saturated=} {n_sat=}"
    # The host's saturation: |obs| clipped at LIMIT before the gain, each clipped entry counted.
    q_lim, n_lim = fp.quantize_observation(obs, input_gain=GAIN, obs_limit=LIMIT)
    assert np.array_equal(got_limited, q_lim) and limited_saturated == n_lim
    assert np.abs(q_lim).max() == round(LIMIT * GAIN * 64) and n_lim == int((np.abs(obs) > LIMIT).sum()) >= 2
    # The host's dither: +-DITHER * DITHER_SIGNS, the sign flipping every control step of 2 Lava steps.
    offsets = dither_offset(np.arange(steps) // 2, DITHER)
    assert np.array_equal(got_dithered, fp.quantize_observation(obs + offsets, input_gain=GAIN)[0])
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
    proc = Quantize(
        shape=(12,),
        input_gain=GAIN,
        obs_limit=LIMIT,
        dither=DITHER,
        steps_per_control=k,
        ramp_steps=ramp,
        preroll_steps=pre,
    )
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
    x = np.clip(obs + dither_offset(control, DITHER), -LIMIT, LIMIT) * f
    np.testing.assert_array_equal(got, np.rint(x * GAIN * 64))
    # The first step carries a quarter of the saturated observation, not of the raw one.
    assert np.abs(got[0]).max() == round(LIMIT * GAIN * 64 / ramp)
