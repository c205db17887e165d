"""``neuroflyer study``: its units, how they resume, and the report's statistics over seeds."""

import json
from pathlib import Path

import numpy as np
import pytest

from neuroflyer.apps.cli import main
from neuroflyer.apps.report import study_report
from neuroflyer.apps.study_units import (
    SHIPPED,
    StudyError,
    StudySettings,
    _commands,
    is_done,
    units_of,
)
from neuroflyer.paths import file_sha256


def test_a_seed_runs_the_shipped_training_command_then_the_default_recipe(tmp_path):
    train, export, evaluate, stress = units_of(StudySettings(out=tmp_path), "3")
    run = tmp_path / "seed-3" / "train"
    assert train.argv == tuple(
        f"train --num-envs 1024 --iterations 800 --seed 3 --torch-threads 1 --out {run}".split()
    )
    assert export.argv == (
        "export",
        "--policy",
        str(run / "policy.pt"),
        "--out",
        str(tmp_path / "seed-3/sdnn.net"),
    )
    assert "--stress" in stress.argv and "--stress" not in evaluate.argv
    for unit in (evaluate, stress):
        assert unit.argv[unit.argv.index("--seed-offset") + 1] == "100000"  # goals training never saw
        assert unit.argv[unit.argv.index("--net") + 1] == export.outputs[0]
    shipped = units_of(StudySettings(out=tmp_path), SHIPPED)
    assert [u.stage for u in shipped] == ["eval", "stress"]
    assert all("--net" not in u.argv and "--policy" not in u.argv for u in shipped)  # the shipped files


def test_a_stopped_training_resumes_from_its_last_checkpoint(tmp_path):
    train = units_of(StudySettings(out=tmp_path, iterations=800), "2")[0]
    run = tmp_path / "seed-2" / "train"
    assert _commands(train) == [list(train.argv)]  # nothing there yet: the command as it is
    run.mkdir(parents=True)
    for it in (0, 50, 100):
        (run / f"model_{it}.pt").write_bytes(b"x")
    (command,) = _commands(train)
    assert command[command.index("--resume") + 1] == str(run / "model_100.pt")
    assert command[command.index("--iterations") + 1] == "699"  # 101 ... 799
    (run / "model_799.pt").write_bytes(b"x")
    assert _commands(train) == [["trim", str(run / "model_799.pt"), str(run / "policy.pt")]]
    (run / "policy.pt").write_bytes(b"x")
    assert _commands(train) == []


def test_a_stopped_evaluation_keeps_its_episodes(tmp_path):
    evaluate = units_of(StudySettings(out=tmp_path), "2")[2]
    assert _commands(evaluate) == [list(evaluate.argv)]
    flown = tmp_path / "seed-2" / "eval" / "episodes.jsonl"
    flown.parent.mkdir(parents=True)
    flown.write_text("")
    assert _commands(evaluate) == [[*evaluate.argv, "--resume"]]


def test_done_means_the_same_command_and_unchanged_outputs(tmp_path):
    unit = units_of(StudySettings(out=tmp_path), "1")[1]  # export
    assert not is_done(unit)
    net = Path(unit.outputs[0])
    net.parent.mkdir(parents=True)
    net.write_bytes(b"network")
    unit.marker.parent.mkdir(parents=True)
    unit.marker.write_text(json.dumps({"argv": list(unit.argv), "outputs": {str(net): file_sha256(net)}}))
    assert is_done(unit)
    net.write_bytes(b"another network")
    assert not is_done(unit)
    unit.marker.write_text(json.dumps({"argv": ["export", "--plain"], "outputs": {}}))
    with pytest.raises(StudyError, match="give a new --out"):
        is_done(unit)


def _results(final_cm: dict, seeds: list[int]) -> dict:
    """A results.json of torch and emulator on both tasks; final errors in cm (median = mean) per backend."""
    rows = []
    for backend, cm in final_cm.items():
        for task in ("random", "undock"):
            r = {"backend": backend, "task": task}
            for m in ("rmse_position_m", "rmse_orientation_deg", "final_orientation_deg", "success_rate"):
                r[f"{m}_axis_mean" if "rmse" in m else m] = {"mean": 0.5, "median": 0.5}
            r["final_orientation_deg"] = {"mean": cm / 2, "median": cm / 2}
            r["final_position_m"] = {"mean": cm / 100, "median": cm / 100}
            r["final_position_m_axis_mean"] = {"mean": cm / 300, "median": cm / 300}
            r["final_orientation_deg_axis_mean"] = {"mean": cm / 6, "median": cm / 6}
            if backend == "emulator":
                r["synops_per_lava_step"] = {"mean": 600.0, "median": 525.0}
                r["dense_macs_per_inference"] = {"mean": 5248.0, "median": 5248.0}
            rows.append(r)
    return {"config": {"seeds": seeds}, "results": rows}


def _stress(success: float) -> dict:
    stats = {"final_position_m": {"median": 0.001}, "final_orientation_deg": {"median": 0.05}}
    row = {
        "title": "nominal",
        "backend": "emulator",
        "tasks": {"random": stats},
        "all": {"success_rate": success},
    }
    return {"seeds": [100000, 100001], "rows": [row]}


def _write_seed(out: Path, label: str, results: dict, stress: dict) -> None:
    folder = out / (label if label == SHIPPED else f"seed-{label}")
    for name, data in (("eval/results.json", results), ("stress/stress.json", stress)):
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(json.dumps(data))


def test_the_report_gives_mean_and_sd_over_seeds_and_names_a_seed_whose_sdnn_misses(tmp_path):
    sdnn_cm = {"1": 0.05, "2": 0.07, "3": 0.3}  # seed 3's SDNN misses 0.1 cm, its ANN does not
    for seed, cm in sdnn_cm.items():
        _write_seed(
            tmp_path,
            seed,
            _results({"torch": 0.01, "emulator": cm}, [100000]),
            _stress(0.5 + 0.1 * int(seed)),
        )
    _write_seed(tmp_path, SHIPPED, _results({"torch": 0.01, "emulator": 0.06}, [100000]), _stress(1.0))
    result = study_report.collect(tmp_path, ["1", "2", "3", "4"])
    assert result["seeds"] == ["1", "2", "3"] and result["missing"] == ["4"]
    finals = np.array(list(sdnn_cm.values())) / 300
    cell = result["table1"]["emulator/random"]["final_position_m_axis_mean"]
    assert cell["mean"] == pytest.approx(finals.mean()) and cell["sd"] == pytest.approx(finals.std(ddof=1))
    success = result["stress"]["nominal/emulator"]["success_rate"]
    assert success["mean"] == pytest.approx(0.7) and success["min"] == pytest.approx(0.6)
    assert {(m["seed"], m["task"]) for m in result["misses"]} == {("3", "random"), ("3", "undock")}
    paths = study_report.write(result, tmp_path / "report")
    text = (tmp_path / "report" / "study.md").read_text()
    assert "seed 3 random (final_position_m, final_orientation_deg)" in text
    assert "| shipped (seed 1) |" in text and "(study_finals.png)" in text
    assert "| 10.0 % |" in text  # 525 synops per Lava step against the dense network's 5248 MACs
    assert {p.name for p in paths} == {"study.md", "study_finals.png", "study.json"}


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--train-seeds", "1,2,1"], "names a seed twice"),
        (["--train-seeds", "1,x"], "comma-separated values"),
        (["--eval-seeds", "0"], "--eval-seeds"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, argv, message):
    try:
        code = main(["study", "--out", str(tmp_path / "s"), *argv, "--report-only"])
    except SystemExit as exc:  # argparse's refusal
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "s" / "study.md").exists()


def test_an_output_that_is_a_file_is_refused(tmp_path, capsys):
    taken = tmp_path / "taken"
    taken.write_text("mine")
    assert main(["study", "--out", str(taken), "--report-only"]) == 2
    assert "is a file" in capsys.readouterr().err and taken.read_text() == "mine"


@pytest.mark.slow
def test_a_small_study_runs_on_two_workers_and_resumes_only_what_is_missing_on_ray(tmp_path, capsys):
    out = tmp_path / "study"
    argv = ["study", "--train-seeds", "5,6", "--num-envs", "64", "--iterations", "3", "--eval-seeds", "2"]
    argv += ["--stress-seeds", "1", "--no-shipped", "--out", str(out)]
    assert main([*argv, "--workers", "2"]) == 0
    first = json.loads((out / "study.json").read_text())
    assert first["seeds"] == ["5", "6"] and not first["missing"]
    markers = sorted(p.relative_to(out) for p in out.glob("seed-*/done/*.json"))
    assert len(markers) == 8
    capsys.readouterr()
    stress = out / "seed-6" / "done" / "stress.json"
    stress.unlink()
    assert main([*argv, "--ray"]) == 0  # the missing unit as a Ray task
    err = capsys.readouterr().err
    assert "1 of 8 units to run (as Ray tasks on a local cluster)" in err
    assert json.loads((out / "study.json").read_text()) == first  # the same flights, the same figures
