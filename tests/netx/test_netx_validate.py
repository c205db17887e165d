"""Files whose metadata describes another network or robot are refused by the one check every backend and
``verify`` use, with one line and exit status 2; weights beyond 8 bits are refused, not clipped."""

import shutil

import h5py
import numpy as np
import pytest
from netx_helpers import write_sdnn

from neuroflyer.apps.cli import main
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.metadata import GROUP, HOST, SdnnMetadata, write_metadata


def _meta(n_in: int, n_out: int) -> SdnnMetadata:
    return SdnnMetadata(
        obs_dim=n_in,
        action_dim=n_out,
        layer_scales=(1.0,),
        codec=HostCodec(input_gain=1.0, output_scale=np.ones(n_out), output_bias=np.zeros(n_out)),
        threshold=0.0,
        input_threshold=0.0,
    )


def _with_metadata(path, meta):
    with h5py.File(path, "r+") as h5:
        write_metadata(h5, meta)
    return path


def _bad_file(kind: str, exported_path, tmp_path):
    """One netx file per defect of the probe list (issue 9, items 11 and 12)."""
    path = tmp_path / f"{kind}.net"
    if kind in ("13_inputs", "5_outputs"):
        n_in, n_out = (13, 6) if kind == "13_inputs" else (12, 5)
        write_sdnn(path, [n_in], [np.full((8, n_in), 2), np.full((n_out, 8), 2)])
        return _with_metadata(path, _meta(n_in, n_out))
    shutil.copy(exported_path, path)
    with h5py.File(path, "r+") as h5:
        attrs = h5[GROUP][HOST].attrs
        if kind == "dense_without_weight":
            del h5["layer/2/weight"]
        elif kind == "output_scale_length":
            attrs["output_scale"] = np.ones(5)
        elif kind == "steps_per_control_0":
            attrs["steps_per_control"] = 0
        elif kind == "input_gain_nan":
            attrs["input_gain"] = np.nan
        elif kind == "weight_9_bits":
            w = h5["layer/1/weight"][()]
            w[0, 0] = 300
            del h5["layer/1/weight"]
            h5["layer/1"].create_dataset("weight", data=w)
    return path


CASES = {
    "13_inputs": "obs_dim=13, but the environment's observation has 12 entries",
    "5_outputs": "action_dim=5, but the environment's action has 6 entries",
    "dense_without_weight": "layer 2 (dense): no 'weight' in the file",
    "output_scale_length": "output_scale must be 6 numbers, got [1.0, 1.0, 1.0, 1.0, 1.0]",
    "steps_per_control_0": "steps_per_control must be an integer in [1, 64], got 0",
    "input_gain_nan": "input_gain must be a finite number in (0, 2047], got nan",
    "weight_9_bits": "weights reach [",
}


ENVIRONMENT = ("13_inputs", "5_outputs")
"""Files that fit their network but not the environment: refused for flying, run by the emulator."""


@pytest.mark.parametrize("kind", CASES)
def test_every_backend_refuses_the_file_before_running(kind, exported, tmp_path, monkeypatch):
    from neuroflyer.envs import eval_env_config
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.emulator_controller import EmulatorController
    from neuroflyer.processes.closed_loop import fly_lava_episodes

    path = _bad_file(kind, exported.path, tmp_path)
    want = CASES[kind]

    def no_network(*args, **kwargs):
        raise AssertionError("a netx Network was built for a file that should have been refused")

    monkeypatch.setattr("lava.lib.dl.netx.hdf5.Network", no_network)
    with pytest.raises(NetxError, match=None) as info:
        EmulatorController.from_file(path)
    assert want in str(info.value)
    if kind not in ENVIRONMENT:  # the emulator runs any shape; flying needs the environment's
        with pytest.raises(NetxError) as info:
            Emulator.from_file(path)
        assert want in str(info.value)
    cfg = eval_env_config("undock")
    with pytest.raises(NetxError) as info:
        fly_lava_episodes("lava-cpu", path, cfg, [0])
    assert want in str(info.value)
    # loihi2 checks the file the same way once its backend is there (lava-loihi is not installed here).
    monkeypatch.setattr("neuroflyer.netx.run_config.loihi2_available", lambda: True)
    with pytest.raises(NetxError) as info:
        fly_lava_episodes("loihi2", path, cfg, [0])
    assert want in str(info.value)


@pytest.mark.parametrize("kind", ["13_inputs", "input_gain_nan", "weight_9_bits"])
def test_verify_refuses_with_one_line(kind, exported, tmp_path, capsys):
    path = _bad_file(kind, exported.path, tmp_path)
    assert main(["verify", str(path), "--steps", "5"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and CASES[kind] in err


def test_weights_beyond_8_bits_are_refused_not_clipped(exported, tmp_path):
    from neuroflyer.netx.network import load_network

    path = _bad_file("weight_9_bits", exported.path, tmp_path)
    with pytest.raises(NetxError, match=r"layer 1 \(dense\): weights reach \[-?\d+, 300\].*8-bit range"):
        load_network(path)
    # The unmodified file is fine: the refusal is about the weight, not the file.
    assert load_network(exported.path).layers[1].n_out == 64
