"""``neuroflyer sweep``: one frontier point per threshold, written as frontier.json and frontier.png, whose
operation counts grow as the threshold falls."""

import json
from pathlib import Path

import numpy as np
import pytest

from neuroflyer.apps.cli import main
from neuroflyer.models.shipped import DEFAULT_POLICY


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    from neuroflyer.apps.calibration import record_observations
    from neuroflyer.models.actor import load_policy

    path = tmp_path_factory.mktemp("sweep") / "obs.npy"
    np.save(path, record_observations(load_policy(DEFAULT_POLICY).actor, range(6000, 6010)))
    return path


def test_operations_grow_as_the_threshold_falls(tmp_path, calibration, capsys):
    out = tmp_path / "frontier"
    args = [
        "sweep",
        "--policy",
        str(DEFAULT_POLICY),
        "--out",
        str(out),
        "--calibration-obs",
        str(calibration),
    ]
    rc = main([*args, "--thresholds", "0.4,0.1,0,0:0.1", "--seeds", "3", "--seed-offset", "300000"])
    assert rc == 0, capsys.readouterr().err
    result = json.loads((out / "frontier.json").read_text())
    assert (out / "frontier.png").stat().st_size > 0
    plain, *points = result["points"]
    # The baseline is the conversion without the levers: no ramp, no host saturation, states to 24.
    assert plain["label"] == "plain conversion 0.1" and plain["threshold"] == 0.1
    from neuroflyer.netx.metadata import read_metadata

    meta = read_metadata(plain["file"])
    assert meta.codec.ramp_steps == 0 and meta.input_threshold == meta.threshold
    assert not meta.codec.preroll and meta.codec.dither == 0
    levered = read_metadata(points[1]["file"])  # 0.1 with the levers: the pre-rolled ramp, the default dither
    assert levered.codec.preroll and levered.codec.ramp_steps == 8
    assert levered.codec.dither == pytest.approx(0.0035)
    assert [p["threshold"] for p in points] == [0.4, 0.1, 0.0, [0.0, 0.1]]
    assert [p["vth_mant"] for p in points] == [[25, 25], [6, 6], [0, 0], [0, 6]]
    ops = [p["synops_fraction"] for p in points]
    assert ops[0] < ops[1] < ops[2] and ops[1] < ops[3]  # one layer at 0 costs more than both at 0.1
    assert all(p["dense_macs"] == 12 * 64 + 64 * 64 + 64 * 6 for p in points)
    for p in points:
        assert p["energy_nj_per_lava_step"] == pytest.approx(p["synops_per_lava_step"] * 22e-3)
        assert set(p["random"]) >= {
            "median_final_cm",
            "median_final_deg",
            "success_rate",
            "rmse_ratio_position",
        }
        assert p["random"]["episodes"] == 3 and p["undock"]["episodes"] == 1
    assert result["paper_sdnn"]["median_final_cm"] == 40.2


def test_sweep_refuses_a_file_as_its_directory(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["sweep", "--policy", str(DEFAULT_POLICY), "--out", str(target)]) == 2
    assert "not a directory" in capsys.readouterr().err


@pytest.mark.parametrize("points", ["0.1,0.1,0.1", "0.1,0.2,0.1", "0.05,0.05:0.05", "0.1,0.1000001"])
def test_a_point_given_twice_is_one_line_and_exit_2(tmp_path, capsys, points):
    out = tmp_path / "sweep"
    with pytest.raises(SystemExit) as info:  # argparse's refusal, before anything runs
        main(["sweep", "--policy", str(DEFAULT_POLICY), "--out", str(out), "--thresholds", points])
    err = capsys.readouterr().err.strip().splitlines()
    assert info.value.code == 2 and "give each threshold once" in err[-1], err
    assert not out.exists()


def _garbage_policy(tmp_path) -> list[str]:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint" * 10)
    return ["--policy", str(bad)]


def _garbage_calibration(tmp_path) -> list[str]:
    bad = tmp_path / "obs.npy"
    bad.write_bytes(b"not an array" * 10)
    return ["--policy", str(DEFAULT_POLICY), "--calibration-obs", str(bad)]


@pytest.mark.parametrize("refusal", [_garbage_policy, _garbage_calibration])
def test_a_refused_sweep_leaves_no_folder_nor_lock_file(tmp_path, capsys, refusal):
    out = tmp_path / "new" / "sweep"
    assert main(["sweep", *refusal(tmp_path), "--out", str(out), "--thresholds", "0.1", "--seeds", "1"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "new").exists()


def _datasets(folder) -> dict:
    """Every dataset of every .net in ``folder``, by (file name, dataset path)."""
    import h5py

    found = {}
    for path in sorted(folder.glob("*.net")):
        with h5py.File(path, "r") as f:

            def keep(name, obj, file=path.name):
                if isinstance(obj, h5py.Dataset):
                    found[file, name] = obj[()]

            f.visititems(keep)
    return found


def _serial_and_parallel(tmp_path, calibration, capsys, options: list[str]) -> tuple[dict, dict]:
    """The sweep of ``options`` on 1 and on 2 workers; asserts they wrote the same frontier.json (wall-clock
    figures apart) and the same .net datasets under the same names; the 2-worker frontier and file names."""
    from same_results import strip_timing

    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"workers{workers}"
        rc = main(
            [
                *("sweep", "--policy", str(DEFAULT_POLICY), "--out", str(out)),
                *("--calibration-obs", str(calibration), *options),
                *("--seeds", "2", "--seed-offset", "300000", "--workers", workers),
            ]
        )
        assert rc == 0, capsys.readouterr().err
        result = strip_timing(json.loads((out / "frontier.json").read_text()))
        for point in result["points"]:
            assert Path(point.pop("file")).parent == out
        runs[workers] = result, _datasets(out)
    (serial, serial_files), (parallel, parallel_files) = runs["1"], runs["2"]
    assert parallel == serial
    assert parallel_files.keys() == serial_files.keys()
    for key, value in serial_files.items():
        np.testing.assert_array_equal(parallel_files[key], value, err_msg=str(key))
    return parallel, {name for name, _ in parallel_files}


def test_two_workers_write_the_serial_frontier_and_files(tmp_path, calibration, capsys):
    """One unit per point, the baseline one of them: on 2 workers the same frontier.json (its order and
    figures) and the same .net files, under the same names, as on 1."""
    result, names = _serial_and_parallel(tmp_path, calibration, capsys, ["--thresholds", "0.4,0:0.1"])
    assert [p["label"] for p in result["points"]] == ["plain conversion 0.1", "levers 0.4", "levers 0:0.1"]
    assert names == {"plain_t0.1.net", "sdnn_t0.4.net", "sdnn_t0:0.1.net"}


@pytest.mark.slow  # about 100 s here: two fine-tunings on each side
def test_two_workers_fine_tune_the_serial_files(tmp_path, calibration, capsys):
    """The fine-tuned point is a unit of its own (converting again, then training with its seeded DAgger)."""
    options = [
        *("--thresholds", "0.1", "--no-baseline", "--finetune"),
        *("--rounds", "1", "--episodes", "2", "--epochs", "1"),
    ]
    result, names = _serial_and_parallel(tmp_path, calibration, capsys, options)
    assert [p["label"] for p in result["points"]] == ["levers 0.1", "levers + finetune 0.1"]
    assert [p["finetuned"] for p in result["points"]] == [False, True]
    assert names == {"sdnn_t0.1.net", "sdnn_t0.1_finetuned.net"}


def test_sigterm_of_a_parallel_sweep_leaves_no_worker_nor_partial_file(tmp_path, calibration):
    """Stopped while both workers convert and fly: no process left, exit 128 + SIGTERM, and in ``--out``
    only finished points' files under their own names (no temporary, no frontier of a part of the sweep)."""
    import signal

    from lava_probe import probe

    out = tmp_path / "frontier"
    args = [
        *("sweep", "--policy", str(DEFAULT_POLICY), "--out", str(out), "--calibration-obs", str(calibration)),
        *("--thresholds", "0.4,0.2,0.1,0.05,0.025,0", "--seeds", "20", "--seed-offset", "300000"),
        *("--workers", "2"),
    ]
    result = probe(args, signal.SIGTERM, tmp_path, children=2, delay_s=1.0)
    assert result.forked_at_signal >= 2, "not mid-run"
    assert result.left == [], f"left running: {result.left}\n{result.output}"
    assert result.returncode == 128 + signal.SIGTERM, result.output
    assert "Traceback" not in result.output, result.output
    names = {"plain_t0.1.net", *(f"sdnn_t{t}.net" for t in ("0.4", "0.2", "0.1", "0.05", "0.025", "0"))}
    left = {p.name for p in out.iterdir()} - {".neuroflyer.lock"}
    assert left < names, left
