"""A tiny report (1 seed, few steps) makes every file; results.json has every key; PNGs are real images."""

import dataclasses
import json
import struct

import numpy as np
import pytest

from neuroflyer.apps.report import figures
from neuroflyer.apps.report.aggregate import RESULT_KEYS
from neuroflyer.apps.report.eval_report import FIGURES, write_report
from neuroflyer.apps.report.flights import FlightJob, FlightOptions, fly_jobs
from neuroflyer.apps.report.store import REPORT_FILES, EpisodeLog, decode
from neuroflyer.envs import eval_env_config

STEPS = 30


def png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    jobs = [
        FlightJob(b, t, dataclasses.replace(eval_env_config(t), episode_length=STEPS), [3])
        for b in ("pd", "torch", "emulator")
        for t in ("undock", "random")
    ]
    log = EpisodeLog(out)
    records = fly_jobs(jobs, FlightOptions(), log, progress=False)
    # MuJoCo's renderer runs in a child process (seconds); test_mujoco_renders_figure_4 covers it.
    report = write_report(out, log.read(), {"command": "test", "device": "cpu"}, gl_backends=())
    return out, records, report


def test_every_file_is_written(tiny_report):
    out, records, report = tiny_report
    assert len(records) == 6 and all(r["complete"] for r in records)
    for name in (*REPORT_FILES, "episodes.jsonl", "run.json", *FIGURES.values()):
        assert (out / name).is_file(), name
    assert report["figure4_renderer"] == "matplotlib-3d"
    assert "matplotlib 3-D drawing" in (out / "report.md").read_text()


def test_results_json_has_every_key(tiny_report):
    out, _, _ = tiny_report
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["results"]) == 6
    for r in doc["results"]:
        missing = [k for k in RESULT_KEYS if k not in r]
        assert not missing, (r["backend"], missing)
        assert r["num_episodes"] == 1 and r["seeds"] == [3]
        assert set(r["final_position_m"]) >= {"mean", "sd", "median"}
    by = {(r["backend"], r["task"]): r for r in doc["results"]}
    sdnn, ann, pd = by["emulator", "random"], by["torch", "random"], by["pd", "random"]
    assert sdnn["energy_source"] == "estimate:loihi-opcount" and ann["energy_source"] == "estimate:ann-45nm"
    assert pd["energy_source"] == "none" and pd["synops_per_inference"] is None
    k = 4  # the shipped SDNN's steps per control step
    assert sdnn["synops_per_inference"]["mean"] == pytest.approx(k * sdnn["synops_per_lava_step"]["mean"])
    assert sdnn["dense_macs_per_inference"]["mean"] == ann["dense_macs_per_inference"]["mean"] == 5248
    assert sdnn["latency_ms_paper_2x_step"]["mean"] == pytest.approx(2 * sdnn["ms_per_lava_step"]["mean"])
    assert sdnn["activity_replay_matches"] == "1/1"
    assert doc["energy_model"]["loihi-opcount"]["synop_j"] == pytest.approx(23.6e-12)


def test_trajectories_hold_every_episode(tiny_report):
    out, records, _ = tiny_report
    with np.load(out / "trajectories.npz") as npz:
        assert npz["torch/undock/position_error_m"].shape == (1, STEPS)
        assert npz["emulator/random/synops_per_lava_step"].shape == (1, 4 * STEPS)
        torch_undock = next(r for r in records if r["backend"] == "torch" and r["task"] == "undock")
        assert np.array_equal(
            npz["torch/undock/position_error_m"][0], decode(torch_undock["series"]["position_error_m"])
        )


def test_tables_put_the_papers_rows_beside_ours(tiny_report):
    out, _, _ = tiny_report
    t1, t2 = (out / "table1_pose.md").read_text(), (out / "table2_energy.md").read_text()
    assert "paper: GPU ANN | random | 0.142 ± 0.048" in t1 and "ANN, torch (CPU) | undock" in t1
    assert "estimate:loihi-opcount" in t2 and "measured:loihi2power (paper)" in t2
    csv_head = (out / "table2_energy.csv").read_text().splitlines()[0]
    assert csv_head.startswith("platform,source,task,Total Energy/inf [J] mean")


def test_pngs_are_real_images_of_the_expected_size(tiny_report):
    out, _, _ = tiny_report
    error_px = (int(figures.ERROR_FIGSIZE[0] * figures.DPI), int(figures.ERROR_FIGSIZE[1] * figures.DPI))
    assert png_size(out / FIGURES["fig1"]) == error_px
    assert png_size(out / FIGURES["fig2"]) == error_px
    assert png_size(out / FIGURES["synops"]) == error_px
    assert png_size(out / FIGURES["fig3"]) == tuple(int(v * figures.DPI) for v in figures.SCATTER_FIGSIZE)
    assert png_size(out / FIGURES["fig4"]) == (3 * 500, 440)  # one 5 x 4.4 in panel per backend, 100 dpi


@pytest.mark.slow
def test_mujoco_renders_figure_4(tiny_report, tmp_path):
    """Where an OpenGL backend works (EGL, or OSMesa from libosmesa6), MuJoCo draws Figure 4 itself."""
    from neuroflyer.apps.report import render

    out, records, _ = tiny_report
    path = tmp_path / "fig4.png"
    used = render.final_pose_figure(render.panels_from_records(records), path)
    if used == "matplotlib-3d":
        pytest.skip("no OpenGL backend for MuJoCo's renderer here (install libosmesa6)")
    assert used in ("mujoco:egl", "mujoco:osmesa") and png_size(path) == (3 * 500, 440)
