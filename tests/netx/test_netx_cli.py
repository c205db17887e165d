import numpy as np
import pytest
import torch
from netx_helpers import PILOTNET, needs_pilotnet, write_sdnn

from neuroflyer.apps.cli import main


def _checkpoint(path, actor, activation="relu"):
    state = {f"actor.{k}": v for k, v in actor.state_dict().items()}
    torch.save({"model_state_dict": state, "infos": {"neuroflyer": {"activation": activation}}}, path)
    return path


def test_export_then_verify(tmp_path, actor, calibration_obs, capsys):
    np.save(tmp_path / "obs.npy", calibration_obs)
    ckpt = _checkpoint(tmp_path / "policy.pt", actor)
    out = tmp_path / "actor.net"
    rc = main(
        ["export", "--policy", str(ckpt), "--out", str(out), "--calibration-obs", str(tmp_path / "obs.npy")]
    )
    printed = capsys.readouterr().out
    assert rc == 0 and out.exists()
    assert "open-loop |action error|" in printed and "threshold 0" in printed
    assert main(["verify", str(out), "--steps", "40"]) == 0
    assert "largest |emulator - Lava| difference: 0 integer units" in capsys.readouterr().out


@needs_pilotnet
def test_verify_pilotnet(capsys):
    assert main(["verify", str(PILOTNET), "--steps", "30", "--seed", "2"]) == 0
    assert "difference: 0 integer units" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["missing", "not_hdf5"])
def test_verify_bad_file_exits_2(tmp_path, case, capsys):
    path = tmp_path / "x.net"
    if case == "not_hdf5":
        path.write_bytes(b"\x00garbage")
    assert main(["verify", str(path)]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err if case == "missing" else "not an HDF5 file" in err


def test_export_checkpoint_with_other_activation_exits_2(tmp_path, actor, calibration_obs, capsys):
    np.save(tmp_path / "obs.npy", calibration_obs)
    ckpt = _checkpoint(tmp_path / "policy.pt", actor, activation="elu")
    rc = main(
        [
            "export",
            "--policy",
            str(ckpt),
            "--out",
            str(tmp_path / "a.net"),
            "--calibration-obs",
            str(tmp_path / "obs.npy"),
        ]
    )
    assert rc == 2 and "activation is 'elu'" in capsys.readouterr().err


def test_bench_refuses_other_shape(tmp_path, capsys):
    path = write_sdnn(tmp_path / "13_5.net", [13], [np.full((8, 13), 2), np.full((5, 8), 2)])
    import argparse

    from neuroflyer.apps import bench_inference

    parser = argparse.ArgumentParser()
    bench_inference.configure(parser)
    assert bench_inference.run(parser.parse_args(["--net", str(path)])) == 2
    assert "expected 12 -> 6" in capsys.readouterr().out


def _export(tmp_path, *extra):
    return ["export", "--policy", str(tmp_path / "policy.pt"), "--out", str(tmp_path / "a.net"), *extra]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--calibration-seeds", "0"], "--calibration-seeds: expected an integer >= 1 and <= 100000"),
        (["--threshold", "nan"], "--threshold: expected a number >= 0 and <= 31.9844"),
        (["--threshold", "inf"], "--threshold: expected a number >= 0 and <= 31.9844"),
        (["--threshold", "100"], "(vThMant = 64 x threshold must fit the 24-bit state), got '100'"),
        (["--input-threshold", "-1"], "--input-threshold: expected a number >= 0"),
        (["--steps-per-control", "0"], "--steps-per-control: expected an integer >= 1 and <= 64"),
        (["--greedy-scales"], "greedy scales choose one scale per layer"),
        (["--input-gain", "nan"], "--input-gain: expected a number > 0 and <= 2047"),
        (["--state-target", "40"], "--state-target: expected a number > 0 and <= 32"),
        (["--out", "DIR"], "is a directory; give a file name"),
        (["--out", "FILE/x.net"], "is a file, not a directory"),
    ],
)
def test_export_refuses_bad_options_before_any_work(tmp_path, actor, monkeypatch, capsys, extra, message):
    _checkpoint(tmp_path / "policy.pt", actor)
    (tmp_path / "DIR").mkdir()
    (tmp_path / "FILE").write_text("")
    extra = [str(tmp_path / e) if e in ("DIR", "FILE/x.net") else e for e in extra]

    def no_calibration(*args, **kwargs):
        raise AssertionError("calibration started before the options were checked")

    monkeypatch.setattr("neuroflyer.apps.calibration.record_episodes", no_calibration)
    monkeypatch.setattr("neuroflyer.models.actor.load_policy", no_calibration)
    try:
        code = main(_export(tmp_path, *extra))
    except SystemExit as exc:  # refused by the option's bound (apps.bounds), in argparse
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "a.net").exists()


def test_export_refuses_a_threshold_that_silences_the_network(tmp_path, actor, calibration_obs, capsys):
    np.save(tmp_path / "obs.npy", calibration_obs)
    _checkpoint(tmp_path / "policy.pt", actor)
    import h5py

    with h5py.File(tmp_path / "a.net", "w") as h5:  # an older netx file (only its kind is checked)
        h5["layer/0/older"] = 1
    older = (tmp_path / "a.net").read_bytes()
    args = [*_export(tmp_path, "--calibration-obs", str(tmp_path / "obs.npy"), "--threshold", "30")]
    rc = main([*args, "--dither", "0"])
    err = capsys.readouterr().err
    assert rc == 2 and "threshold 30" in err and "silences" in err and "dense1, dense2" in err, err
    # A dither of 0.6 keeps dense1 sending, but dense2 stays silent: still refused.
    rc = main([*args, "--dither", "0.6"])
    err = capsys.readouterr().err
    assert rc == 2 and "silences dense2" in err, err
    assert (tmp_path / "a.net").read_bytes() == older, "a refused export must not replace the file"
    assert list(tmp_path.glob(".a.*")) == [], "no temporary file left behind"
