"""``neuroflyer fly``: bad input is refused before flying, and a stopped flight still writes its episode."""

import json

import pytest

from neuroflyer.apps.cli import main
from neuroflyer.processes import backends


def test_a_diverged_simulation_exits_2_and_keeps_the_partial_episode(tmp_path, capsys):
    out = tmp_path / "ep.json"
    assert main(["fly", "--backend", "emulator", "--thrust-scale", "1e6", "--json", str(out)]) == 2
    assert "diverged" in capsys.readouterr().err
    record = json.loads(out.read_text())
    assert record["partial"] and record["diverged"] and record["error"].startswith("SimulationDiverged")
    assert record["control_steps"] == len(record["position_error_m"]) >= 1


def test_ctrl_c_writes_the_steps_flown(tmp_path, monkeypatch):
    real = backends.make_controller

    def interrupting(*args, **kwargs):
        inner, calls = real(*args, **kwargs), []

        def controller(obs):
            calls.append(1)
            if len(calls) == 6:
                raise KeyboardInterrupt
            return inner(obs)

        return controller

    monkeypatch.setattr(backends, "make_controller", interrupting)
    out = tmp_path / "ep.json"
    assert main(["fly", "--backend", "pd", "--json", str(out)]) == 130
    record = json.loads(out.read_text())
    assert (
        record["partial"] and record["control_steps"] == 5 and record["error"].startswith("KeyboardInterrupt")
    )


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--backend", "pd", "--policy", "models"], "takes no --policy"),
        (["--backend", "torch", "--policy", "models"], "is a directory"),
        (["--json", "."], "is a directory"),
        (["--json", "README.md/ep.json"], "is a file, not a directory"),
    ],
)
def test_bad_input_is_one_line_and_exit_2_before_flying(argv, message, capsys):
    assert main(["fly", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_a_negative_seed_is_refused(capsys):
    with pytest.raises(SystemExit) as info:
        main(["fly", "--seed", "-1"])
    assert info.value.code == 2 and "integer >= 0 and <= 4294967295" in capsys.readouterr().err
