import json
import subprocess
import sys

from neuroflyer.apps.cli import COMMANDS, main

METRICS = (
    "final_position_m",
    "final_orientation_deg",
    "rmse_position_m",
    "rmse_orientation_deg",
    "success_rate",
)
BARE = ("models", "train", "apps", "netx", "processes", "envs")


def test_help_lists_every_subcommand_with_its_line(capsys):
    try:
        main(["--help"])
    except SystemExit:
        pass
    out = capsys.readouterr().out
    for name, (_, help_text) in COMMANDS.items():
        assert name in out and help_text.split()[0] in out


def test_fly_pd_prints_metrics_and_writes_json(tmp_path, capsys):
    out = tmp_path / "ep.json"
    assert main(["fly", "--backend", "pd", "--task", "undock", "--json", str(out)]) == 0
    assert "final error" in capsys.readouterr().out
    record = json.loads(out.read_text())
    assert record["final_position_m"] < 0.01 and len(record["position_error_m"]) == 200
    for key in ("final_orientation_deg", "rmse_position_m", "rmse_orientation_deg"):
        assert key in record


def test_eval_writes_one_record_per_backend_and_task(tmp_path):
    assert (
        main(
            [
                "eval",
                "--backends",
                "pd,torch",
                "--tasks",
                "undock,random",
                "--seeds",
                "3",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    results = json.loads((tmp_path / "results.json").read_text())["results"]
    assert [(r["backend"], r["task"]) for r in results] == [
        ("pd", "undock"),
        ("pd", "random"),
        ("torch", "undock"),
        ("torch", "random"),
    ]
    for r in results:
        for key in (
            "final_position_m",
            "final_orientation_deg",
            "rmse_position_m",
            "rmse_orientation_deg",
            "success_rate",
        ):
            assert set(r[key]) >= {"mean", "sd"}
        assert r["num_episodes"] == 3


def test_no_bare_top_level_packages_are_importable_outside_the_repo(tmp_path):
    code = f"import importlib.util as u; print([m for m in {BARE!r} if u.find_spec(m)])"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def test_errors_print_a_message_and_exit_2(tmp_path, capsys):
    assert main(["fly", "--backend", "torch", "--policy", str(tmp_path / "missing.pt")]) == 2
    assert "does not exist" in capsys.readouterr().err
    junk = tmp_path / "junk.net"
    junk.write_text("not hdf5")
    assert main(["fly", "--backend", "emulator", "--policy", str(junk)]) == 2
    assert "junk.net" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path / "gone.pt"), "--out", str(tmp_path / "run")]) == 2
    assert "gone.pt does not exist" in capsys.readouterr().err
