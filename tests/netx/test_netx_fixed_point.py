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


def test_dequantize_undoes_output_scale_and_adds_bias_then_clips():
    meta = _meta()
    y = np.array([[1 << 18, -(1 << 16)], [1 << 22, 0]])
    a = fp.dequantize_action(y, meta)
    np.testing.assert_allclose(a[0], [0.5 + 0.1, -0.5 - 0.2])
    np.testing.assert_allclose(a[1], [1.0, -0.2])


def test_sign_extend_24():
    raw = np.array([0x000001, 0xFFFFFF, 0x800000, 0x7FFFFF, 0x1FFFFFE])
    assert fp.sign_extend_24(raw).tolist() == [1, -1, -(1 << 23), (1 << 23) - 1, -2]
