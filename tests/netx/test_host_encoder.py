"""The in-place host Delta encoder against ``fixed_point.delta_encode`` (its reference), step by step: messages,
state and saturation counts bit for bit, held observations re-encoded included, at every width and threshold it
takes; other settings fall back to the reference."""

import numpy as np
import pytest

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.host_encoder import HostEncoder, ReferenceEncoder, host_encoder


def observations(rng, steps: int, batch: int) -> np.ndarray:
    """(T, B, 12) quantized observations as the codec gives them (|q| <= 2047): small walks, jumps between the
    extremes (they saturate 16-bit messages and leave residues), held values."""
    q = np.cumsum(rng.integers(-40, 41, (steps, batch, 12)), axis=0)
    jumps = rng.random((steps, batch, 1)) < 0.2
    q = np.where(jumps, rng.choice([-fp.INPUT_INT_LIMIT, fp.INPUT_INT_LIMIT], (steps, batch, 12)), q)
    return np.clip(q, -fp.INPUT_INT_LIMIT, fp.INPUT_INT_LIMIT).astype(np.int32)


@pytest.mark.parametrize("bits", [1, 8, 16, 24])
@pytest.mark.parametrize("vth_mant", [0, 6, fp.VTH_MANT_MAX])
@pytest.mark.parametrize("batch", [1, 7])
def test_the_in_place_encoder_equals_the_reference(bits, vth_mant, batch):
    rng = np.random.default_rng(bits * 1000 + vth_mant + batch)
    vth = vth_mant << (fp.SPIKE_EXP + fp.STATE_EXP)
    fast = host_encoder((batch, 12), vth, bits)
    assert isinstance(fast, HostEncoder)
    ref = ReferenceEncoder((batch, 12), vth, bits)
    saturated = sent = 0
    for q in observations(rng, 60, batch):
        for _ in range(3):  # the observation held: the encoder runs again on the same q
            got, n = fast.encode(q)
            want, n_want = ref.encode(q)
            np.testing.assert_array_equal(got, want)
            assert n == n_want
            np.testing.assert_array_equal(fast.act, ref.act)
            np.testing.assert_array_equal(fast.residue, ref.residue)
            saturated, sent = saturated + n, sent + np.count_nonzero(want)
    assert sent > 0
    if bits <= 16 and vth_mant < fp.VTH_MANT_MAX:
        assert saturated > 0, "the saturated path must be exercised"
    fast.reset()
    assert not fast.act.any() and not fast.residue.any()


def test_settings_beyond_the_proof_go_to_the_reference():
    assert isinstance(host_encoder((1, 12), 1 << 23, 16), ReferenceEncoder)
    assert isinstance(host_encoder((1, 12), -1, 16), ReferenceEncoder)
    assert isinstance(host_encoder((1, 12), 4096, 25), ReferenceEncoder)
    with pytest.raises(ValueError):
        HostEncoder((1, 12), 1 << 23)


@pytest.mark.parametrize("bits", [1, 8, 16])
@pytest.mark.parametrize("vth_mant", [0, 6])
@pytest.mark.parametrize("batch", [1, 200])
def test_encode_again_on_the_saturated_robots_equals_the_reference(bits, vth_mant, batch):
    """A held observation after a saturating call: ``encode_again`` (the rows that saturated alone) against
    the reference encoder run on every robot, messages, counts and state."""
    rng = np.random.default_rng(bits * 100 + vth_mant + batch)
    vth = vth_mant << (fp.SPIKE_EXP + fp.STATE_EXP)
    fast, ref = HostEncoder((batch, 12), vth, bits), ReferenceEncoder((batch, 12), vth, bits)
    again = 0
    for q in observations(rng, 40, batch):
        got, n = fast.encode(q)
        for i in range(4):  # the observation held
            want, n_want = ref.encode(q)
            np.testing.assert_array_equal(got, want)
            assert n == n_want
            np.testing.assert_array_equal(fast.act, ref.act)
            np.testing.assert_array_equal(fast.residue, ref.residue)
            if not n or i == 3:  # nothing saturated: a held observation sends nothing more (the controller
                break  # skips it)
            got, n = fast.encode_again()
            again += 1
    assert again > 0, "encode_again must be exercised"
