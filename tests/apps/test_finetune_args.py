"""``neuroflyer finetune``'s options become ``FinetuneConfig`` fields: the action delays its rounds also fly."""

import pytest

from neuroflyer.apps.cli import build_parser
from neuroflyer.apps.finetune import finetune_config
from neuroflyer.netx.finetune.train import FinetuneConfig

REQUIRED = ["finetune", "--policy", "p.pt", "--out", "o.net"]


@pytest.mark.parametrize(
    ("given", "delays"),
    [
        ([], FinetuneConfig.action_delays),
        (["--action-delays", "2,4"], (2, 4)),
        (["--action-delays", "none"], ()),
    ],
)
def test_the_action_delays_reach_the_config(given, delays):
    args = build_parser(["finetune"]).parse_args([*REQUIRED, *given])
    assert finetune_config(args, "chip").action_delays == delays


def test_a_delay_of_no_steps_is_refused_in_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser(["finetune"]).parse_args([*REQUIRED, "--action-delays", "0,4"])
    assert exc.value.code == 2 and "--action-delays" in capsys.readouterr().err
