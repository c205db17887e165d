"""The host codec: each setting does what its equation says, the file keeps it in one versioned subgroup, files
of the first layout read into it, and a reader refuses what it does not know."""

import shutil

import h5py
import numpy as np
import pytest

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.dither import DITHER_SIGNS
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import ControlClock, HostCodec, check_setting
from neuroflyer.netx.metadata import GROUP, HOST, V1_HOST, read_metadata

SCALE, BIAS = np.array([2.0, 0.5]), np.array([0.1, -0.2])


def codec(**settings) -> HostCodec:
    return HostCodec(**{"input_gain": 2.0, "output_scale": SCALE, "output_bias": BIAS, **settings})


def test_the_gain_scales_rounds_and_saturates_at_the_input_neurons_12_bits():
    x, n_sat = codec().encode(np.array([[0.01, -0.5], [100.0, -100.0]]), 1)
    assert x.dtype == np.int32
    assert x.tolist() == [[1, -64], [fp.INPUT_INT_LIMIT, -fp.INPUT_INT_LIMIT]]  # round(0.01 * 2 * 64) = 1
    assert n_sat == 2
    assert (fp.INPUT_INT_LIMIT << 12) < (1 << 23) <= ((fp.INPUT_INT_LIMIT + 1) << 12)
    assert fp.saturation_point(2.0) * 2.0 * 64 == fp.INPUT_INT_LIMIT


def test_obs_limit_clips_before_the_gain_and_its_own_point_changes_nothing():
    obs = np.array([[0.3, -0.7], [1.2, -3.0], [50.0, -0.01]])
    x, n_sat = codec(obs_limit=1.0).encode(obs, 1)
    assert x.tolist() == [[38, -90], [128, -128], [128, -1]]  # round(clip(obs, +-1) * 128)
    assert n_sat == 3
    want = np.clip(np.rint(obs * 128), -fp.INPUT_INT_LIMIT, fp.INPUT_INT_LIMIT)
    for same in (codec(obs_limit=fp.saturation_point(2.0)), codec()):
        got, n = same.encode(obs, 1)
        assert got.tolist() == want.tolist() and n == 1


def test_input_scales_give_each_entry_its_own_gain_and_saturate_at_its_own_point(tmp_path):
    obs = np.array([[0.01, -0.01], [0.5, 20.0]])
    per_entry = codec(input_scales=[1.0, 8.0])
    x, n_sat = per_entry.encode(obs, 1)
    assert x.tolist() == [[1, -10], [64, fp.INPUT_INT_LIMIT]]  # rint(obs * 2 * [1, 8] * 64), 12-bit clip
    assert n_sat == 1
    assert codec(input_scales=[1.0, 1.0]).encode(obs, 1)[0].tolist() == codec().encode(obs, 1)[0].tolist()
    per_entry.check(2, 2)
    assert HostCodec.from_attrs(per_entry.to_attrs(), "here").input_scales.tolist() == [1.0, 8.0]
    assert HostCodec.from_attrs(codec().to_attrs(), "here").input_scales.size == 0


def test_the_dither_adds_amplitude_times_signs_flipping_every_control_step():
    signs = np.array([1.0, -1.0])
    c = codec(dither=0.25, dither_signs=signs, steps_per_control=3)
    obs = np.zeros((9, 2))
    x, _ = c.encode(obs, np.arange(1, 10))
    flips = np.repeat([1, -1, 1], 3)[:, None]
    assert x.tolist() == (flips * signs * 0.25 * 128).astype(int).tolist()
    assert not codec(dither=0.25).encode(obs, np.arange(1, 10))[0].any()  # no signs, no dither
    assert not codec(dither_signs=signs).encode(obs, np.arange(1, 10))[0].any()  # no amplitude, none


def test_the_ramp_scales_the_saturated_observation_over_its_first_steps():
    c = codec(obs_limit=1.0, ramp_steps=4)
    obs = np.array([3.0, 0.5])
    got = [c.encode(obs, t)[0].tolist() for t in range(1, 7)]
    want = [np.rint(np.array([1.0, 0.5]) * min(1, t / 4) * 128).astype(int).tolist() for t in range(1, 7)]
    assert got == want and got[0] == [32, 16]


def test_the_preroll_puts_the_ramp_before_the_first_control_step():
    c = codec(ramp_steps=8, steps_per_control=4, preroll=True, dither=0.1, dither_signs=[1.0, 1.0]).clock
    assert c == ControlClock(4, 8) and codec(ramp_steps=8, preroll=False).clock == ControlClock(4, 0)
    assert c.steps_of_control(first=True) == 12 and c.steps_of_control(first=False) == 4
    assert c.episode_steps(3) == 8 + 12
    t = np.arange(1, c.episode_steps(3) + 1)
    assert c.control_step(t).tolist() == [0] * 12 + [1] * 4 + [2] * 4
    assert [c.control_step(int(s)) for s in t] == c.control_step(t).tolist()
    assert t[c.readout()].tolist() == [12, 16, 20] == [c.read_step(i) for i in range(3)]
    assert [int(s) for s in t if c.is_readout(s)] == [12, 16, 20]  # each control step's last Lava step
    inside = ControlClock(4, 0)
    assert inside.control_step(t[:8]).tolist() == [0] * 4 + [1] * 4
    assert t[inside.readout()].tolist() == [4, 8, 12, 16, 20]
    assert [int(s) for s in t if inside.is_readout(s)] == [4, 8, 12, 16, 20]


def test_the_clocks_delay_counts_the_control_steps_an_output_lags_its_observation():
    """Simulated: an output ``depth`` Lava steps behind its input, read at each control step's last step."""
    for k in (1, 2, 3, 4, 8):
        for p in (0, 5):
            clock = ControlClock(k, p)
            for depth in range(5):
                read = clock.read_step(7)  # control step 7's action
                fed = clock.control_step(read - depth)  # the control step whose observation reached it
                assert clock.delay(depth) == 7 - fed, (k, p, depth)


def test_the_clock_holds_each_control_steps_values_as_the_host_feeds_them():
    per_control = np.array([[1.0, 2.0], [3.0, 4.0]])
    held = ControlClock(3, 2).hold(per_control)
    assert held[:, 0].tolist() == [1, 1] + [1, 1, 1] + [3, 3, 3]  # P copies of the first, then K of each
    assert ControlClock(2).hold(per_control[None], axis=1).shape == (1, 4, 2)


@pytest.mark.parametrize("k, p", [(0, 0), (4, -1), (2.0, 0), (True, 0)])
def test_a_clock_without_a_step_is_refused(k, p):
    with pytest.raises(NetxError, match="control clock"):
        ControlClock(k, p)


def test_the_message_width_bounds_the_hosts_delta_encoding():
    q = np.array([fp.INPUT_INT_LIMIT, 3], np.int32)
    zero = np.zeros(2, np.int32)
    m16, _, r16, n16 = codec().delta_encode(q, zero, zero, 0)
    m20, _, r20, n20 = codec(message_bits=20).delta_encode(q, zero, zero, 0)
    assert m16.tolist() == [(1 << 15) - 1, 3 << 6] and n16 == 1 and r16[0] > 0
    assert m20.tolist() == [fp.INPUT_INT_LIMIT << 6, 3 << 6] and n20 == 0 and not r20.any()


def test_decode_undoes_the_output_scale_adds_the_bias_and_clips():
    y = np.array([[1 << 18, -(1 << 16)], [1 << 22, 0]])
    a = codec().decode(y)
    np.testing.assert_allclose(a, [[0.5 + 0.1, -0.5 - 0.2], [1.0, -0.2]])
    np.testing.assert_array_equal(codec(output_bias=[0.0, 0.0]).decode(y[:1]), [[0.5, -0.5]])


@pytest.mark.parametrize(
    "bad, field",
    [
        ({"input_gain": 0.0}, "input_gain"),
        ({"output_scale": [1.0, 0.0]}, "output_scale"),
        ({"output_bias": [1.0]}, "output_bias"),
        ({"steps_per_control": 0}, "steps_per_control"),
        ({"ramp_steps": -1}, "ramp_steps"),
        ({"obs_limit": -1.0}, "obs_limit"),
        ({"dither": np.nan}, "dither"),
        ({"dither_signs": [1.0, 1.0, 1.0]}, "dither_signs"),
        ({"message_bits": 0}, "message_bits"),
        ({"input_scales": [1.0, 1.0, 1.0]}, "input_scales"),
        ({"input_scales": [1.0, 0.5]}, "input_scales"),
        ({"input_scales": [1.0, fp.INPUT_INT_LIMIT]}, "input_scales"),
    ],
)
def test_check_names_the_bad_setting(bad, field):
    codec().check(2, 2)
    with pytest.raises(NetxError, match=field):
        codec(**bad).check(2, 2)


@pytest.mark.parametrize(
    "name, bad",
    [
        ("steps_per_control", 65),
        ("steps_per_control", 0),
        ("ramp_steps", 10**6),
        ("dither", 2.0),
        ("preroll", 1),
    ],
)
def test_one_table_bounds_the_codec_the_reader_and_the_recipe(exported, tmp_path, name, bad):
    """``BOUNDS`` is the one description: the codec's check, the file reader and the recipe say the same."""
    from neuroflyer.netx.recipe import ConversionRecipe

    def says(call) -> str:
        with pytest.raises(NetxError) as info:
            call()
        return str(info.value).split(": ", 1)[1] if ": " in str(info.value) else str(info.value)

    want = says(lambda: check_setting(name, bad, "here"))
    assert name in want and "\n" not in want
    assert says(lambda: codec(**{name: bad}).check(2, 2)).endswith(want)
    assert says(lambda: ConversionRecipe(**{name: bad}).check()) == want
    path = tmp_path / "bad.net"
    shutil.copy(exported.path, path)
    with h5py.File(path, "r+") as h5:
        h5[GROUP][HOST].attrs[name] = bad
    assert says(lambda: read_metadata(path)).endswith(want)


def test_the_file_holds_the_codec_in_one_versioned_subgroup(exported):
    with h5py.File(exported.path, "r") as h5:
        attrs = dict(h5[GROUP][HOST].attrs)
        flat = set(h5[GROUP].attrs)
    assert attrs.pop("schema_version") == 1
    assert set(attrs) == {f for f in HostCodec.__dataclass_fields__}
    assert not flat & set(attrs)  # nothing of the host's outside its subgroup
    meta = read_metadata(exported.path)
    for name in HostCodec.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(meta.codec, name), getattr(exported.meta.codec, name))


def write_v1(src, dst, **extra):
    """``src`` rewritten in the first layout: the host's settings flat in ``neuroflyer/``, format_version 1."""
    shutil.copy(src, dst)
    new_names = {new: old for old, new in V1_HOST.items()}
    with h5py.File(dst, "r+") as h5:
        host = dict(h5[GROUP][HOST].attrs)
        del h5[GROUP][HOST]
        for name, value in host.items():
            if name in new_names:
                h5[GROUP].attrs[new_names[name]] = value
        h5[GROUP].attrs["format_version"] = 1
        for name, value in extra.items():
            h5[GROUP].attrs[name] = value
    return dst


def test_a_first_layout_file_reads_into_the_same_codec(exported, tmp_path):
    old = read_metadata(write_v1(exported.path, tmp_path / "v1.net"))
    for name in HostCodec.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(old.codec, name), getattr(exported.meta.codec, name))
    np.testing.assert_array_equal(old.codec.dither_signs, DITHER_SIGNS)  # version 1 knew Astrobee's only
    assert old.threshold == exported.meta.threshold and old.report == exported.meta.report


def test_the_shipped_file_reads_into_a_codec():
    from neuroflyer.models.shipped import DEFAULT_NET
    from neuroflyer.netx.metadata import FORMAT_VERSION

    with h5py.File(DEFAULT_NET, "r") as h5:
        assert int(h5[GROUP].attrs["format_version"]) == FORMAT_VERSION
    c = read_metadata(DEFAULT_NET).codec
    assert (c.ramp_steps, c.preroll, c.steps_per_control) == (8, True, 4) and c.dither > 0
    np.testing.assert_array_equal(c.dither_signs, DITHER_SIGNS)  # the ASTROBEE preset's, carried by the file


def test_a_first_layout_file_reads_its_sigma_delta_model(exported, tmp_path):
    path = write_v1(exported.path, tmp_path / "old.net", corrected_sigma_delta=True)
    with h5py.File(path, "r+") as h5:
        del h5[GROUP].attrs["sigma_delta_model"]
    assert read_metadata(path).sigma_delta_model == "corrected"


@pytest.mark.parametrize(
    "where, name, value, says",
    [
        (GROUP, "format_version", 3, "format_version 3"),
        (GROUP, "ramp_extension", 2, "unknown neuroflyer metadata attribute 'ramp_extension'"),
        (f"{GROUP}/{HOST}", "schema_version", 2, "host schema_version 2"),
        (f"{GROUP}/{HOST}", "jitter", 0.1, "unknown host attribute 'jitter'"),
    ],
)
def test_what_the_reader_does_not_know_is_refused_in_one_line(exported, tmp_path, where, name, value, says):
    path = tmp_path / "newer.net"
    shutil.copy(exported.path, path)
    with h5py.File(path, "r+") as h5:
        h5[where].attrs[name] = value
    with pytest.raises(NetxError) as info:
        read_metadata(path)
    assert says in str(info.value) and str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_missing_host_setting_is_named(exported, tmp_path):
    path = tmp_path / "short.net"
    shutil.copy(exported.path, path)
    with h5py.File(path, "r+") as h5:
        del h5[GROUP][HOST].attrs["input_gain"]
    with pytest.raises(NetxError, match=f"{path}.*'input_gain'"):
        read_metadata(path)
