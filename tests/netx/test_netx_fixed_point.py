import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.metadata import SdnnMetadata


def _meta(gain=2.0):
    return SdnnMetadata(
        obs_dim=2,
        action_dim=2,
        input_gain=gain,
        output_scale=np.array([2.0, 0.5]),
        output_bias=np.array([0.1, -0.2]),
        layer_scales=(1.0,),
        threshold=0.09375,
        input_threshold=0.0,
    )


def test_quantize_rounds_scales_and_saturates():
    x, n_sat = fp.quantize_observation(np.array([[0.01, -0.5], [100.0, -100.0]]), _meta(gain=2.0))
    assert x.dtype == np.int32
    assert x[0].tolist() == [1, -64]  # round(0.01 * 2 * 64) = 1, -0.5 * 128 = -64
    assert x[1].tolist() == [fp.INPUT_INT_LIMIT, -fp.INPUT_INT_LIMIT]
    assert n_sat == 2
    # The saturation limit keeps the Delta neuron's state (a_in << 12) inside 24 bits.
    assert (fp.INPUT_INT_LIMIT << 12) < (1 << 23) <= ((fp.INPUT_INT_LIMIT + 1) << 12)


def test_the_hosts_saturation_clips_before_the_gain_and_old_files_quantize_as_before():
    import dataclasses

    obs = np.array([[0.3, -0.7], [1.2, -3.0], [50.0, -0.01]])
    meta = dataclasses.replace(_meta(gain=2.0), obs_limit=1.0)
    x, n_sat = fp.quantize_observation(obs, meta)
    assert x.tolist() == [[38, -90], [128, -128], [128, -1]]  # round(clip(obs, +-1) * 128)
    assert n_sat == 3
    # A file that records the input neuron's own point (every file before the host's saturation) is unchanged.
    own = dataclasses.replace(meta, obs_limit=fp.saturation_point(2.0))
    for m in (own, _meta(gain=2.0)):
        got = fp.quantize_observation(obs, m)
        want = np.clip(np.rint(obs * 128), -fp.INPUT_INT_LIMIT, fp.INPUT_INT_LIMIT)
        assert got[0].tolist() == want.tolist() and got[1] == 1
    assert fp.saturation_point(2.0) * 2.0 * 64 == fp.INPUT_INT_LIMIT


def test_dequantize_undoes_output_scale_and_adds_bias_then_clips():
    meta = _meta()
    y = np.array([[1 << 18, -(1 << 16)], [1 << 22, 0]])
    a = fp.dequantize_action(y, meta)
    np.testing.assert_allclose(a[0], [0.5 + 0.1, -0.5 - 0.2])
    np.testing.assert_allclose(a[1], [1.0, -0.2])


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
