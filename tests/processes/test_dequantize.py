"""The dequantize adapter against the host codec's ``decode`` (CPU and Loihi 2 word formats)."""

import numpy as np
from lava.magma.core.run_conditions import RunSteps
from lava.proc.io import sink, source

from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.run_config import sim_config
from neuroflyer.processes.dequantize.process import Dequantize

SCALE = np.array([2.0, 1.0, 0.5, 4.0, 1.5, 3.0])
BIAS = np.array([0.1, -0.2, 0.0, 0.05, 0.3, -0.1])


def test_dequantize_cpu_and_loihi_words():
    steps = 8
    y = np.random.default_rng(2).integers(-(1 << 19), 1 << 19, size=(steps, 6)).astype(np.int32)
    y[5, 1] = (1 << 23) + 5  # beyond 24 bits: fine in the CPU's int32, wraps on Loihi 2
    src = source.RingBuffer(data=y.T.copy())
    codec = HostCodec(input_gain=1.0, output_scale=SCALE, output_bias=BIAS)
    cpu = Dequantize(codec=codec)
    chip = Dequantize(codec=codec, sign_extend=True)
    out_cpu = sink.RingBuffer(shape=(6,), buffer=steps)
    out_chip = sink.RingBuffer(shape=(6,), buffer=steps)
    src.s_out.connect(cpu.inp)
    src.s_out.connect(chip.inp)
    cpu.out.connect(out_cpu.a_in)
    chip.out.connect(out_chip.a_in)
    extra = {source.RingBuffer: source.PySendModelFixed, sink.RingBuffer: sink.PyReceiveModelFloat}
    try:
        src.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(extra=extra))
        got_cpu, got_chip = out_cpu.data.get().T, out_chip.data.get().T
        counts = [int(cpu.saturated.get()[0]), int(cpu.overflow.get()[0]), int(chip.overflow.get()[0])]
    finally:
        src.stop()

    want_cpu = np.clip(y / 2**18 / SCALE + BIAS, -1, 1)
    np.testing.assert_array_equal(codec.decode(y), want_cpu)
    want_chip = codec.decode(((y.astype(np.int64) & 0xFFFFFF) ^ 0x800000) - 0x800000)
    np.testing.assert_array_equal(got_cpu, want_cpu)
    np.testing.assert_array_equal(got_chip, want_chip)
    assert got_chip[5, 1] != got_cpu[5, 1], "the out-of-range word must wrap only in the Loihi 2 format"
    n_clipped = int(np.count_nonzero(np.abs(want_cpu) >= 1.0))
    assert counts == [
        n_clipped,
        1,
        0,
    ], f"{counts=} (saturated, overflow on CPU, overflow after sign extension)"
    assert n_clipped > 0


def test_a_held_output_decodes_and_counts_at_every_step():
    """The model decodes an output equal to the last step's once; actions and counts are still per step."""
    rng = np.random.default_rng(3)
    rows = rng.integers(-(1 << 21), 1 << 21, size=(3, 6)).astype(np.int32)
    rows[1, 2] = 1 << 24  # beyond 24 bits: one overflow per step it is held
    y = np.repeat(rows, [2, 3, 1], axis=0)
    steps = len(y)
    src = source.RingBuffer(data=y.T.copy())
    codec = HostCodec(input_gain=1.0, output_scale=SCALE, output_bias=BIAS)
    proc = Dequantize(codec=codec)
    out = sink.RingBuffer(shape=(6,), buffer=steps)
    src.s_out.connect(proc.inp)
    proc.out.connect(out.a_in)
    extra = {source.RingBuffer: source.PySendModelFixed, sink.RingBuffer: sink.PyReceiveModelFloat}
    try:
        src.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(extra=extra))
        got, counts = out.data.get().T, [int(proc.saturated.get()[0]), int(proc.overflow.get()[0])]
    finally:
        src.stop()
    want = codec.decode(y)
    np.testing.assert_array_equal(got, want)
    assert counts == [int(np.count_nonzero(np.abs(want) >= 1.0)), 3] and counts[0] > 3, counts
