import h5py
import numpy as np
import pytest
from netx_helpers import PILOTNET, needs_pilotnet, write_sdnn

from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.network import (
    DELTA,
    SIGMA,
    SIGMA_DELTA,
    load_network,
    netx_optimize_weight_bits,
)
from neuroflyer.netx.validate import load_astrobee_sdnn


def test_optimize_weight_bits_matches_netx():
    from lava.lib.dl.netx.utils import optimize_weight_bits

    rng = np.random.default_rng(0)
    cases = [
        rng.integers(-128, 128, (5, 7)) * 2,
        rng.integers(0, 40, (3, 4)) * 2,
        -rng.integers(1, 60, (3, 4)),
        rng.integers(-300, 300, (4, 4)),
        np.array([[64, 0], [0, 64]]),
    ]
    for w in cases:
        ours = netx_optimize_weight_bits(w.copy())
        theirs = optimize_weight_bits(w.copy())
        np.testing.assert_array_equal(ours[0], theirs[0])
        assert ours[1:] == (theirs[1], theirs[2]), w


@needs_pilotnet
def test_pilotnet_layers_are_read_as_netx_builds_them():
    net = load_network(PILOTNET)
    assert [layer.neuron for layer in net.layers] == [DELTA, SIGMA_DELTA, SIGMA_DELTA, SIGMA_DELTA, SIGMA]
    assert [(layer.n_in, layer.n_out) for layer in net.layers] == [
        (2560, 2560),
        (2560, 100),
        (100, 50),
        (50, 10),
        (10, 1),
    ]
    assert [layer.vth_mant for layer in net.layers[:4]] == [0, 23, 1, 6]
    assert net.input_is_delta


@pytest.mark.parametrize("kind", ["missing", "text", "hdf5_without_layers"])
def test_bad_files_raise_netx_error(tmp_path, kind):
    path = tmp_path / "bad.net"
    if kind == "text":
        path.write_text("not a network")
    elif kind == "hdf5_without_layers":
        with h5py.File(path, "w") as h5:
            h5.create_group("something")
    with pytest.raises(
        NetxError,
        match={"missing": "does not exist", "text": "not an HDF5", "hdf5_without_layers": "no 'layer'"}[kind],
    ):
        load_network(path)


def test_other_shape_is_refused_where_ours_is_required(tmp_path):
    path = write_sdnn(tmp_path / "13_5.net", [13], [np.full((8, 13), 2), np.full((5, 8), 2)])
    net = load_network(path)
    assert (net.n_in, net.n_out) == (13, 5)
    with pytest.raises(NetxError, match="13 inputs and 5 outputs; expected 12 -> 6"):
        load_astrobee_sdnn(path)


def test_unsupported_layer_type_is_named(tmp_path):
    path = write_sdnn(tmp_path / "conv.net", [4], [np.full((3, 4), 2), np.full((2, 3), 2)])
    with h5py.File(path, "r+") as h5:
        del h5["layer/1/type"]
        h5["layer/1"].create_dataset("type", (1,), "S10", [b"conv"])
    with pytest.raises(NetxError, match="layer 1.*'conv' is not supported"):
        load_network(path)


def test_the_network_without_its_input_block_is_what_reading_from_layer_1_gives(exported):
    """The closed loop and the emulator take the Dense blocks from the network already read, not the file."""
    from neuroflyer.models.shipped import DEFAULT_NET

    for path in (DEFAULT_NET, exported.path):
        full, read = load_network(path), load_network(path, first_layer=1)
        held = full.without_input()
        assert held.path == read.path and len(held.layers) == len(read.layers) == len(full.layers) - 1
        for ours, theirs in zip(held.layers, read.layers, strict=True):
            for name, value in vars(theirs).items():
                mine = getattr(ours, name)
                assert np.array_equal(mine, value) if isinstance(value, np.ndarray) else mine == value, name
    with pytest.raises(NetxError, match="not an Input"):
        load_network(exported.path, first_layer=1).without_input()
