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


# ---------------------------------------------------------- planted links and FIFOs (issue 28, 3)
from damage import PLANTS, deadline, plant, tree_digests  # noqa: E402

from neuroflyer.apps.report.store import EPISODES, MANIFEST, REPORT_FILES  # noqa: E402
from neuroflyer.errors import NeuroflyerError  # noqa: E402
from neuroflyer.folder_lock import LOCK_NAME, release_all  # noqa: E402

RUN_NAMES = (LOCK_NAME, MANIFEST, EPISODES, *REPORT_FILES)


@pytest.mark.parametrize("kind", PLANTS)
@pytest.mark.parametrize("name", RUN_NAMES)
def test_a_link_or_fifo_planted_at_a_report_name_is_refused_before_anything_is_written(tmp_path, name, kind):
    out, outside = tmp_path / "out", tmp_path / "outside"
    out.mkdir()
    outside.mkdir()
    victim = plant(out / name, kind, outside)
    before = tree_digests(outside)
    try:
        for resume in (False, True):
            with deadline(10), pytest.raises(NeuroflyerError) as refused:
                check_output_dir(out, overwrite=not resume, resume=resume)
            text = str(refused.value)
            assert "\n" not in text and name in text and "regular file" in text, text
            release_all()
    finally:
        release_all()
    assert tree_digests(outside) == before and victim.exists() == (kind == "link")


def test_a_linked_figures_folder_is_refused(tmp_path):
    out, outside = tmp_path / "out", tmp_path / "outside"
    out.mkdir()
    outside.mkdir()
    plant(out / "figures", "dir_link", outside)
    before = tree_digests(outside)
    try:
        with pytest.raises(OutputError, match="figures .*symbolic link"):
            check_output_dir(out, resume=True)
    finally:
        release_all()
    assert tree_digests(outside) == before


@pytest.mark.parametrize("kind", PLANTS)
def test_episodes_are_never_appended_through_a_link(tmp_path, kind):
    outside = tmp_path / "outside"
    outside.mkdir()
    log = EpisodeLog(tmp_path)
    victim = plant(log.path, kind, outside)
    before = tree_digests(outside)
    record = {"backend": "pd", "task": "undock", "seed": 1, "complete": True}
    with deadline(10):
        with pytest.raises(NeuroflyerError, match="regular file"):
            log.append([record])
        with pytest.raises(NeuroflyerError):
            log.read()
    assert tree_digests(outside) == before and victim.exists() == (kind == "link")
