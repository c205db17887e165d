"""``HostPlan`` against the codec it plans for: the same integers, saturation counts and actions, bit for bit, on
random codecs (every setting it reads) and on the shipped file's codec with real observations."""

import itertools

import numpy as np
import pytest

from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.dither import DITHER_SIGNS
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.host_plan import HostPlan
from neuroflyer.netx.synthetic import episode_observations
from neuroflyer.netx.validate import load_astrobee_sdnn


def random_codec(rng, variant: tuple) -> HostCodec:
    dither, limit, scales, ramp, head, clip = variant
    gain = float(rng.uniform(2.0, 40.0))
    return HostCodec(
        input_gain=gain,
        output_scale=rng.uniform(0.5, 9.0, 6),
        output_bias=rng.normal(scale=0.1, size=6),
        obs_limit=limit * fp.saturation_point(gain),  # below its own point it clips, above it does nothing
        dither=0.004 if dither else 0.0,
        dither_signs=DITHER_SIGNS if dither else np.zeros(0),
        ramp_steps=ramp,
        preroll=ramp == 6,
        head=head,
        clip_actions=clip,
        action_low=rng.uniform(-1.5, -0.5, 6),
        action_high=rng.uniform(0.5, 1.5, 6),
        input_scales=rng.uniform(1.0, 3.0, 12) if scales else np.zeros(0),
    )


VARIANTS = list(
    itertools.product([False, True], [0.0, 0.5, 2.0], [False, True], [0, 6, 9], ["", "tanh"], [True])
)
VARIANTS += [(True, 0.5, True, 9, "tanh", False), (False, 0.0, False, 0, "", False)]


@pytest.mark.parametrize("variant", VARIANTS, ids=str)
def test_the_plan_encodes_and_decodes_as_its_codec(variant):
    rng = np.random.default_rng(abs(hash(variant)) % 2**32)
    codec = random_codec(rng, variant)
    for batch in (1, 5):
        plan = HostPlan(codec, batch, 12, 6)
        for t in range(1, 24):  # through the ramp and past it, both dither signs
            obs = rng.normal(scale=[0.05, 1.0, 30.0][t % 3], size=(batch, 12))
            got, n = plan.encode(obs, t)
            want, n_want = codec.encode(obs, t)
            assert got.dtype == np.int32
            np.testing.assert_array_equal(got, want)
            assert n == n_want
        y = rng.integers(-(1 << 23), 1 << 23, (batch, 6)).astype(np.int32)
        y[0, :2] = [0, 1 << 18]
        np.testing.assert_array_equal(plan.decode(y), codec.decode(y))


def test_the_plan_of_the_shipped_codec_on_real_observations():
    _, meta = load_astrobee_sdnn(DEFAULT_NET)
    codec = meta.codec
    obs = episode_observations(2, 60, seed=3).reshape(-1, 2, 12)  # two robots at different points
    plan = HostPlan(codec, 2, meta.obs_dim, meta.action_dim)
    saturated = 0
    for t, o in enumerate(obs, start=1):
        got, n = plan.encode(o, t)
        want, n_want = codec.encode(o, t)
        np.testing.assert_array_equal(got, want)
        assert n == n_want
        saturated += n
    assert np.count_nonzero(got) > 6, "a silent encoding would make the comparison vacuous"
    y = np.random.default_rng(0).integers(-(1 << 21), 1 << 21, (2, 6)).astype(np.int32)
    np.testing.assert_array_equal(plan.decode(y), codec.decode(y))
