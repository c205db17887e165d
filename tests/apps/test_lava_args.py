"""The board-selection helper every loihi2 command shares: options, then lava-loihi's own variables, else a
one-line refusal naming both; nothing is asked of a run that does not fly loihi2."""

import argparse

import pytest

from neuroflyer.apps.lava_args import BoardNotSelected, add_board_args, board_from_args

VARIABLES = ("PARTITION", "BOARD", "NXSDKHOST", "LOIHI_GEN")


@pytest.fixture
def parse(monkeypatch):
    for name in VARIABLES:
        monkeypatch.delenv(name, raising=False)
    # As if lava-loihi were installed: the helper checks it before the board.
    monkeypatch.setattr("neuroflyer.netx.run_config.loihi2_available", lambda: True)
    monkeypatch.setattr("neuroflyer.compat.lava.loihi_conflict", lambda: None)
    parser = argparse.ArgumentParser()
    add_board_args(parser, power=True)
    return parser.parse_args


def test_no_board_is_refused_naming_options_and_variables(parse):
    with pytest.raises(BoardNotSelected) as info:
        board_from_args(parse([]), ["loihi2"])
    message = str(info.value)
    assert "\n" not in message
    for word in ("--partition", "--board", "--loihi-host", "PARTITION", "BOARD", "NXSDKHOST"):
        assert word in message, word
    assert board_from_args(parse([]), ["lava-cpu", "emulator"]).partition is None  # nothing asked


def test_options_then_variables(parse, monkeypatch):
    options = board_from_args(parse(["--partition", "kp", "--loihi-gen", "N3C1"]), ["loihi2"])
    assert (options.partition, options.loihi_gen, options.chips, options.power_steps) == (
        "kp",
        "N3C1",
        8,
        10_000,
    )
    monkeypatch.setenv("NXSDKHOST", "10.0.0.7")
    monkeypatch.setenv("LOIHI_GEN", "N3C1")
    options = board_from_args(parse([]), ["loihi2"])
    assert (options.host, options.loihi_gen, options.partition) == ("10.0.0.7", "N3C1", None)
    monkeypatch.setenv("LOIHI_GEN", "N9Z9")
    with pytest.raises(BoardNotSelected, match=r"\$LOIHI_GEN=N9Z9 is no Loihi 2 generation"):
        board_from_args(parse([]), ["loihi2"])
    with pytest.raises(SystemExit):  # refused by the option's bound (apps.bounds.CHIPS) before any board
        parse(["--partition", "kp", "--loihi-chips", "0"])


@pytest.mark.parametrize("text, bound", [("0", None), ("2.5", 2.5), ("3600", 3600.0)])
def test_stall_timeout_0_means_never(text, bound):
    from neuroflyer.apps.lava_args import add_run_args, stall_s

    parser = argparse.ArgumentParser()
    add_run_args(parser)
    assert stall_s(parser.parse_args(["--stall-timeout", text])) == bound
    assert "0: never" in parser.format_help()


@pytest.mark.parametrize("text", ["-1", "nan", "inf", "3601", "x"])
def test_a_stall_timeout_out_of_bounds_is_refused(text, capsys):
    from neuroflyer.apps.lava_args import add_run_args

    parser = argparse.ArgumentParser()
    add_run_args(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(["--stall-timeout", text])
    assert "--stall-timeout" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["eval", "fly", "preflight", "bench"])
def test_every_command_with_the_option_takes_stall_timeout_0(command, tmp_path):
    """0 reaches the Lava runs as no bound (``lava_runtime.run_graph``'s ``stall_s=None``: no watchdog)."""
    from neuroflyer.apps.cli import build_parser
    from neuroflyer.apps.evaluate import plan_from_args
    from neuroflyer.apps.lava_args import stall_s

    argv = [command, *(["lava"] if command == "bench" else []), "--stall-timeout", "0"]
    args = build_parser(argv).parse_args(argv)
    assert stall_s(args) is None
    if command == "eval":
        args.out = tmp_path / "eval"
        assert plan_from_args(args).lava.stall_s is None
