"""``eval --faults``: every (kind, rate, controller) row flown and written; bad input refused before it flies."""

import json

import pytest

from neuroflyer.apps import faults
from neuroflyer.apps.cli import main
from neuroflyer.apps.report.faults_report import first_below, markdown


@pytest.mark.slow  # 28 short rows and the compensation's 16 calibration flights: about 40 s on 2 loaded cores
def test_every_row_is_flown_and_written(tmp_path):
    result = faults.sweep(["dead"], [100000], progress=None, episode_length=10)
    cases = 1 + len(faults.SWEEP["dead"])
    assert len(result["rows"]) == cases * len(faults.VARIANTS)
    json_path, md_path, png_path = faults.write(result, tmp_path)
    assert png_path.read_bytes().startswith(b"\x89PNG")
    saved = json.loads(json_path.read_text())
    assert markdown(saved) == md_path.read_text()
    table = md_path.read_text()
    for variant, _ in faults.VARIANTS:
        assert variant in table
    assert "| dead | 0.05 |" in table
    scrub = next(r for r in saved["rows"] if r["variant"] == "SDNN + state scrub" and r["kind"] == "nominal")
    plain = next(r for r in saved["rows"] if r["variant"] == "SDNN" and r["kind"] == "nominal")
    assert scrub["lava_steps_per_episode"] == plain["lava_steps_per_episode"]  # 10 steps: no scrub yet
    every_dead = [r for r in saved["rows"] if r["kind"] == "dead" and r["variant"] == "SDNN"]
    assert [r["rate"] for r in every_dead] == list(faults.SWEEP["dead"])
    # --report-only redraws the table and the figure from faults.json, flying nothing.
    md_path.unlink()
    assert main(["eval", "--faults", "--report-only", "--out", str(tmp_path)]) == 0
    assert md_path.read_text() == markdown(saved)


def test_the_threshold_is_the_first_rate_below_target():
    rows = [
        {"kind": "state", "variant": "SDNN", "rate": r, "success": s}
        for r, s in ((1, 1.0), (10, 0.995), (100, 0.5), (1000, 1.0))
    ]
    assert first_below({"rows": rows, "target": 0.99}, "state", "SDNN") == (10, 100)
    assert first_below({"rows": rows[:2], "target": 0.99}, "state", "SDNN") == (10, None)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--fault-kinds", "weight,meteor"], "--fault-kinds: unknown meteor"),
        (["--stress"], "--faults and --stress"),
        (["--report-only"], "is not the rows of an earlier --faults run"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, args, message):
    out = tmp_path / "out"
    rc = main(["eval", "--faults", "--out", str(out), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and message in err[0], err
    assert not out.exists()
