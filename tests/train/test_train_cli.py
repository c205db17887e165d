"""``neuroflyer train``: every bad value gets one line and exit 2 before any work starts."""

import pytest

from neuroflyer.apps.cli import main


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--num-envs", "0"], "num_envs must be a whole number of at least 1, got 0"),
        (["--num-envs", "-5"], "num_envs must be a whole number of at least 1, got -5"),
        (["--torch-threads", "0"], "torch_threads must be a whole number of at least 1, got 0"),
        (["--iterations", "0"], "iterations must be a whole number of at least 1, got 0"),
        (["--seed", "-1"], "seed must be a whole number of at least 0, got -1"),
    ],
)
def test_bad_values_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"neuroflyer train: {message}"
    assert not out.exists()


@pytest.mark.parametrize("where", ["file", "under_a_file"])
def test_out_that_cannot_be_a_directory_exits_2(tmp_path, capsys, where):
    blocker = tmp_path / "f"
    blocker.write_text("keep me")
    out = blocker if where == "file" else blocker / "run"
    assert main(["train", "--out", str(out), "--num-envs", "1", "--iterations", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("neuroflyer train: run directory (--out)") and "\n" not in err, err
    assert blocker.read_text() == "keep me"
