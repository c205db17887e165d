"""``neuroflyer train``: every bad value gets one line and exit 2 before any work starts."""

import pytest

from neuroflyer.apps.cli import main


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--num-envs", "0"], "argument --num-envs: expected an integer >= 1 and <= "),
        (["--num-envs", "-5"], "argument --num-envs: expected an integer >= 1 and <= "),
        (["--torch-threads", "0"], "argument --torch-threads: expected an integer >= 1 and <= "),
        (["--iterations", "0"], "argument --iterations: expected an integer >= 1 and <= 10000"),
        (["--seed", "-1"], "argument --seed: expected an integer >= 0 and <= 4294967295 (seeds are 32-bit)"),
    ],
)
def test_bad_values_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as info:
        main(["train", "--out", str(out), *args])
    err = capsys.readouterr().err.strip()
    assert info.value.code == 2 and err.startswith(f"neuroflyer train: {message}") and "\n" not in err, err
    assert not out.exists()


def test_a_saved_config_beyond_the_bounds_is_refused_too():
    from neuroflyer.errors import ConfigError
    from neuroflyer.train.config import TrainConfig
    from neuroflyer.train.limits import max_num_envs

    with pytest.raises(ConfigError, match=f"num_envs must be at most {max_num_envs()}"):
        TrainConfig(num_envs=max_num_envs() + 1).validate()


@pytest.mark.parametrize("where", ["file", "under_a_file"])
def test_out_that_cannot_be_a_directory_exits_2(tmp_path, capsys, where):
    blocker = tmp_path / "f"
    blocker.write_text("keep me")
    out = blocker if where == "file" else blocker / "run"
    assert main(["train", "--out", str(out), "--num-envs", "1", "--iterations", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("neuroflyer train: run directory (--out)") and "\n" not in err, err
    assert blocker.read_text() == "keep me"
