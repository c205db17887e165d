import numpy as np

from neuroflyer.netx import fixed_point as fp


def sign_extend_24(x):
    """The two's-complement reading of the low 24 bits of each word, written out."""
    x = np.asarray(x).astype(np.int64) & 0xFFFFFF
    return (x ^ 0x800000) - 0x800000


def test_chip_words_are_sign_extended_by_lava_dls_dequantize():
    rng = np.random.default_rng(0)
    edges = [0, 1, 0xFFFFFF, 0x800000, 0x7FFFFF, 0x1FFFFFE, -1, -(1 << 23), (1 << 31) - 1, -(1 << 31)]
    raw = np.concatenate([edges, rng.integers(-(1 << 31), 1 << 31, 2000)]).astype(np.int32)
    got = fp.output_to_float(raw, chip_words=True)
    assert type(fp.chip_dequantizer()).__module__ == "lava.lib.dl.netx.sequential_modules"
    np.testing.assert_array_equal(got * (1 << fp.OUTPUT_EXP), sign_extend_24(raw))
    assert sign_extend_24(edges[:6]).tolist() == [0, 1, -1, -(1 << 23), (1 << 23) - 1, -2]
    # Words already inside 24 bits read the same either way.
    inside = rng.integers(-(1 << 23), 1 << 23, 500).astype(np.int32)
    np.testing.assert_array_equal(
        fp.output_to_float(inside & 0xFFFFFF, chip_words=True), fp.output_to_float(inside)
    )


def test_quantize_8bit_is_slayers():
    import torch

    from neuroflyer.compat import lava_dl

    slayer = lava_dl.import_slayer()
    x = np.random.default_rng(1).normal(scale=2.5, size=5000).astype(np.float32)  # some beyond +-3.97
    # The synapse pre-hook of every sigma-delta block: its neuron's quantize_8bit.
    neuron = slayer.neuron.sigma_delta.Neuron(threshold=0.1, activation=torch.nn.functional.relu)
    assert neuron.w_scale == fp.WEIGHT_SCALE
    theirs = neuron.quantize_8bit(torch.as_tensor(x), descale=True).numpy()
    ours = fp.quantize_8bit(x, descale=True)
    np.testing.assert_array_equal(ours, theirs)
    np.testing.assert_array_equal(fp.quantize_8bit(x), theirs / 64)
    clipped = np.mean((fp.weight_integers(x) > 254) | (fp.weight_integers(x) < -256))
    assert fp.clip_fraction(x) == clipped > 0
    assert set(np.unique(ours % 2)) == {0} and ours.min() == -256 and ours.max() == 254
