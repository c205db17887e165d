"""``neuroflyer study``: its units, how they resume, and the report's statistics over seeds."""

import json
from pathlib import Path

import numpy as np
import pytest

from neuroflyer.apps.cli import main
from neuroflyer.apps.report import study_report
from neuroflyer.apps.study_units import (
    MARKER_FORMAT,
    SHIPPED,
    StudyError,
    StudySettings,
    _commands,
    is_done,
    units_of,
)
from neuroflyer.paths import file_sha256


def test_a_seed_runs_the_shipped_training_command_then_the_shipped_conversion(tmp_path):
    train, convert, evaluate, stress = units_of(StudySettings(out=tmp_path), "3")
    assert train.argv == tuple(
        "train --num-envs 1024 --iterations 800 --seed 3 --torch-threads 1 --out seed-3/train".split()
    )
    assert convert.argv == ("finetune", "--policy", "seed-3/train/policy.pt", "--out", "seed-3/sdnn.net")
    assert convert.inputs == train.outputs and evaluate.inputs == stress.inputs == (
        *train.outputs,
        *convert.outputs,
    )
    assert "--stress" in stress.argv and "--stress" not in evaluate.argv
    for unit in (evaluate, stress):
        assert unit.argv[unit.argv.index("--seed-offset") + 1] == "100000"  # goals training never saw
        assert unit.argv[unit.argv.index("--net") + 1] == convert.outputs[0]
    # Run with the study folder's paths made absolute (the command's own folder may be anywhere).
    assert convert.runnable(list(convert.argv)) == [
        "finetune",
        "--policy",
        str(tmp_path / "seed-3/train/policy.pt"),
        "--out",
        str(tmp_path / "seed-3/sdnn.net"),
    ]
    shipped = units_of(StudySettings(out=tmp_path), SHIPPED)
    assert [u.stage for u in shipped] == ["eval", "stress"]
    assert all("--net" not in u.argv and "--policy" not in u.argv and not u.inputs for u in shipped)


def test_a_stopped_training_resumes_from_its_last_checkpoint(tmp_path):
    train = units_of(StudySettings(out=tmp_path, iterations=800), "2")[0]
    run = tmp_path / "seed-2" / "train"
    assert _commands(train) == [list(train.argv)]  # nothing there yet: the command as it is
    run.mkdir(parents=True)
    for it in (0, 50, 100):
        (run / f"model_{it}.pt").write_bytes(b"x")
    (command,) = _commands(train)
    assert command[command.index("--resume") + 1] == "seed-2/train/model_100.pt"
    assert command[command.index("--iterations") + 1] == "699"  # 101 ... 799
    resumed = train.runnable(command)
    assert resumed[resumed.index("--resume") + 1] == str(run / "model_100.pt")
    (run / "model_799.pt").write_bytes(b"x")
    assert _commands(train) == [["trim", "seed-2/train/model_799.pt", "seed-2/train/policy.pt"]]
    assert train.runnable(_commands(train)[0])[1:] == [str(run / "model_799.pt"), str(run / "policy.pt")]
    (run / "policy.pt").write_bytes(b"x")
    assert _commands(train) == []


def test_a_stopped_evaluation_keeps_its_episodes(tmp_path):
    evaluate = units_of(StudySettings(out=tmp_path), "2")[2]
    assert _commands(evaluate) == [list(evaluate.argv)]
    flown = tmp_path / "seed-2" / "eval" / "episodes.jsonl"
    flown.parent.mkdir(parents=True)
    flown.write_text("")
    assert _commands(evaluate) == [[*evaluate.argv, "--resume"]]


def _marker(unit, **changes) -> None:
    """The marker ``run_unit`` writes for ``unit`` from its files as they are now."""
    record = {
        "format": MARKER_FORMAT,
        "argv": list(unit.argv),
        "inputs": {p: file_sha256(unit.path(p)) for p in unit.inputs},
        "outputs": {p: file_sha256(unit.path(p)) for p in unit.outputs},
        **changes,
    }
    unit.marker.parent.mkdir(parents=True, exist_ok=True)
    unit.marker.write_text(json.dumps(record))


def test_done_means_the_same_command_inputs_and_outputs(tmp_path):
    train, convert = units_of(StudySettings(out=tmp_path), "1")[:2]
    assert not is_done(convert)
    policy, net = train.path(train.outputs[0]), convert.path(convert.outputs[0])
    policy.parent.mkdir(parents=True)
    policy.write_bytes(b"policy")
    net.write_bytes(b"network")
    _marker(convert)
    assert is_done(convert)
    net.write_bytes(b"another network")
    assert not is_done(convert)
    _marker(convert)
    policy.write_bytes(b"another policy")  # the SDNN was made from the old one: convert runs again
    assert not is_done(convert)
    _marker(convert, argv=["finetune", "--plain"])
    with pytest.raises(StudyError, match="give a new --out"):
        is_done(convert)


@pytest.mark.parametrize(
    "text",
    [
        "[]",
        "null",
        '"done"',
        "3",
        "{}",
        '{"format": 2, "argv": "export"}',
        '{"format": 2, "argv": [1, 2]}',
        "{",
    ],
)
def test_a_damaged_marker_runs_its_unit_again(tmp_path, text):
    unit = units_of(StudySettings(out=tmp_path), "1")[0]
    unit.marker.parent.mkdir(parents=True)
    unit.marker.write_text(text)
    assert is_done(unit) is False


def test_a_marker_with_absolute_paths_of_an_earlier_format_runs_its_unit_again(tmp_path):
    unit = units_of(StudySettings(out=tmp_path), "1")[0]
    unit.marker.parent.mkdir(parents=True)
    old = [str(tmp_path / a) if a.startswith("seed-") else a for a in unit.argv]
    unit.marker.write_text(json.dumps({"argv": old, "outputs": {}}))
    assert is_done(unit) is False  # not refused as another study's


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


def _stress(success: float, delayed: tuple[float, float] = (1.0, 1.0)) -> dict:
    """The nominal row's SDNN ``success``, and the SDNN's and ANN's at 4 steps of delay (``delayed``)."""
    stats = {"final_position_m": {"median": 0.001}, "final_orientation_deg": {"median": 0.05}}
    rows = [
        {"title": title, "backend": backend, "tasks": {"random": stats}, "all": {"success_rate": rate}}
        for title, backend, rate in (
            ("nominal", "emulator", success),
            (study_report.DELAY_ROW, "emulator", delayed[0]),
            (study_report.DELAY_ROW, "torch", delayed[1]),
        )
    ]
    return {"seeds": [100000, 100001], "rows": rows}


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
            _stress(0.5 + 0.1 * int(seed), delayed=(0.85, 0.95) if seed == "2" else (0.8, 0.95)),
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
    assert "| 85 % / 95 % (within 10 points) |" in text and "| 80 % / 95 % (not within 10 points) |" in text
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


class FakeCommands:
    """``study_units._run`` standing in for the real commands (each would train or fly for minutes): it writes
    each command's outputs from its inputs' bytes and records the commands, by stage and seed folder."""

    def __init__(self):
        self.ran: list[tuple[str, str]] = []

    def __call__(self, argv: list[str], unit) -> int:
        assert all(not a.startswith("seed-") for a in argv)  # run with absolute paths
        self.ran.append((unit.stage, unit.folder))
        out = Path(argv[argv.index("--out") + 1])
        read = b"".join(
            Path(argv[argv.index(o) + 1]).read_bytes() for o in ("--policy", "--net") if o in argv
        )
        if unit.stage == "train":
            out.mkdir(parents=True, exist_ok=True)
            iterations = int(argv[argv.index("--iterations") + 1])
            (out / f"model_{iterations - 1}.pt").write_bytes(b"checkpoint")
            (out / "policy.pt").write_bytes(f"policy of seed {unit.label}".encode())
        elif unit.stage == "convert":
            out.write_bytes(b"sdnn of " + read)
        else:
            out.mkdir(parents=True, exist_ok=True)
            cm = 0.01 + len(read) / 1e4  # what it flew shows in its figures
            if unit.stage == "eval":
                (out / "results.json").write_text(json.dumps(_results({"torch": cm, "emulator": cm}, [1])))
            else:
                (out / "stress.json").write_text(json.dumps(_stress(0.9)))
        return 0


@pytest.fixture
def fake(monkeypatch):
    commands = FakeCommands()
    monkeypatch.setattr("neuroflyer.apps.study_units._run", commands)
    return commands


STUDY = ["study", "--train-seeds", "1,2", "--iterations", "3", "--num-envs", "8", "--eval-seeds", "1"]
STUDY += ["--stress-seeds", "1", "--no-shipped", "--workers", "1"]


def test_a_replaced_policy_runs_every_stage_after_it_again(tmp_path, fake, capsys):
    out = tmp_path / "study"
    assert main([*STUDY, "--out", str(out)]) == 0
    assert len(fake.ran) == 8
    before = (out / "seed-1" / "eval" / "results.json").read_text()
    fake.ran.clear()
    assert main([*STUDY, "--out", str(out)]) == 0
    assert fake.ran == []  # all done
    (out / "seed-1" / "train" / "policy.pt").write_bytes(b"a policy trained elsewhere")
    capsys.readouterr()
    assert main([*STUDY, "--out", str(out)]) == 0
    assert "4 of 8 units to run" in capsys.readouterr().err
    # train only records the new policy (its checkpoints are complete); everything after it runs again
    assert fake.ran == [("convert", "seed-1"), ("eval", "seed-1"), ("stress", "seed-1")]
    assert b"a policy trained elsewhere" in (out / "seed-1" / "sdnn.net").read_bytes()
    assert (out / "seed-1" / "eval" / "results.json").read_text() != before
    marker = json.loads((out / "seed-1" / "done" / "eval.json").read_text())
    assert marker["inputs"]["seed-1/train/policy.pt"] == file_sha256(out / "seed-1/train/policy.pt")


def test_a_moved_study_folder_resumes_and_reports(tmp_path, fake, capsys):
    out = tmp_path / "study"
    assert main([*STUDY, "--out", str(out)]) == 0
    report = json.loads((out / "study.json").read_text())
    moved = tmp_path / "elsewhere" / "study"
    moved.parent.mkdir()
    out.rename(moved)
    fake.ran.clear()
    capsys.readouterr()
    assert main([*STUDY, "--out", str(moved), "--report-only"]) == 0
    assert json.loads((moved / "study.json").read_text()) == report
    (moved / "seed-2" / "done" / "stress.json").unlink()
    assert main([*STUDY, "--out", str(moved)]) == 0
    assert "1 of 8 units to run" in capsys.readouterr().err and fake.ran == [("stress", "seed-2")]
    assert not out.exists()  # nothing written where the folder was


def test_a_study_folder_in_the_package_data_is_refused_without_a_flag_it_lacks(tmp_path, capsys):
    from neuroflyer.paths import package_data_dir

    data = package_data_dir()
    for option in ("--out", "--publish"):
        argv = [
            "study",
            "--report-only",
            "--out",
            str(data / "study" if option == "--out" else tmp_path / "s"),
        ]
        if option == "--publish":
            argv += ["--publish", str(data)]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "a study never writes there" in err[0], err
        assert "--allow-package-data" not in err[0]
    assert not (data / "study").exists()


def test_a_study_runs_the_published_studys_seeds_unless_told():
    from neuroflyer.apps.cli import build_parser

    args = build_parser(["study"]).parse_args(["study"])
    published = Path(__file__).resolve().parents[2] / "docs" / "study" / "study.md"
    title = published.read_text().splitlines()[0]  # "# Study over 8 training seeds (1, 2, ...)"
    seeds = title[title.index("(") + 1 : title.index(")")].replace(" ", "")
    assert args.train_seeds == seeds == "1,2,3,4,5,6,7,8"
