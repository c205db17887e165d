"""The report directory: refused when unusable, never clobbered, episodes appended and read back exactly."""

import json

import numpy as np
import pytest

from neuroflyer.apps.report.store import (
    EpisodeLog,
    OutputError,
    check_output_dir,
    clean,
    clear_report,
    decode,
    encode,
    write_manifest,
)


def test_unusable_output_paths_are_refused(tmp_path):
    a_file = tmp_path / "f"
    a_file.write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        check_output_dir(a_file)
    with pytest.raises(OutputError, match="lies under"):
        check_output_dir(a_file / "sub" / "dir")
    in_the_way = tmp_path / "r"
    (in_the_way / "results.json").mkdir(parents=True)
    with pytest.raises(OutputError, match="in the way"):
        check_output_dir(in_the_way, overwrite=True)
    with pytest.raises(OutputError, match="cannot write"):
        check_output_dir("/proc/neuroflyer-report")


def test_a_report_is_kept_unless_overwritten_and_only_its_files_go(tmp_path):
    out = check_output_dir(tmp_path / "out")
    (out / "notes.txt").write_text("mine")
    (out / "figures").mkdir()
    (out / "figures" / "my_plot.png").write_bytes(b"mine")
    (out / "figures" / "fig1_position_error.png").write_bytes(b"old")
    (out / "results.json").write_text("{}")
    write_manifest(out, {"report_files": ["results.json", "figures/fig1_position_error.png"]})
    with pytest.raises(OutputError, match="already holds a report"):
        check_output_dir(out)
    check_output_dir(out, overwrite=True)
    clear_report(out)
    # the lock file of the run that holds the folder (neuroflyer.folder_lock) stays
    assert sorted(p.name for p in out.rglob("*")) == [
        ".neuroflyer.lock",
        "figures",
        "my_plot.png",
        "notes.txt",
    ]


def test_episode_log_appends_and_survives_a_cut_line(tmp_path):
    log = EpisodeLog(tmp_path)
    first = {"backend": "pd", "task": "undock", "label": "", "seed": 0, "complete": False, "x": float("nan")}
    log.append([first])
    log.append([{**first, "complete": True, "x": 1.5}])  # flown again after a stop: the complete record wins
    log.append([{**first, "seed": 1}])
    with log.path.open("a") as f:
        f.write('{"backend": "pd", "ta')  # a kill in the middle of a write
    records = log.read()
    assert [(r["seed"], r["complete"], r["x"]) for r in records] == [(0, True, 1.5), (1, False, None)]


def test_arrays_round_trip_exactly_and_json_stays_strict():
    a = np.array([[0.1, np.pi], [1e-300, -2.5]])
    assert np.array_equal(decode(json.loads(json.dumps(encode(a)))), a)
    assert clean({"a": np.float32(2.0), "b": [np.inf, np.int64(3)], "c": np.arange(2)}) == {
        "a": 2.0,
        "b": [None, 3],
        "c": [0, 1],
    }
