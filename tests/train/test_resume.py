"""Resuming: only the project's own architecture, one-line errors for bad checkpoints, nothing overwritten, and
the curriculum carried on where it stopped."""

import json

import pytest
import torch
from torch import nn

from neuroflyer.apps.cli import main
from neuroflyer.envs import EnvConfig
from neuroflyer.models.actor import CheckpointError
from neuroflyer.train.config import CurriculumConfig, TrainConfig
from neuroflyer.train.run_dir import RunDirError
from neuroflyer.train.runner import train


def tiny(**kw):
    return TrainConfig(num_envs=16, iterations=2, num_steps_per_env=8, save_interval=1, torch_threads=1, **kw)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return torch.load(train(tiny(), tmp_path_factory.mktemp("run"), command="test"), weights_only=False)


def edited(ckpt, path, edit):
    ckpt = {**ckpt, "infos": {"neuroflyer": json.loads(json.dumps(ckpt["infos"]["neuroflyer"]))}}
    ckpt["model_state_dict"] = dict(ckpt["model_state_dict"])
    edit(ckpt, ckpt["infos"]["neuroflyer"])
    torch.save(ckpt, path)
    return path


def resume_cli(tmp_path, ckpt_path, capsys):
    rc = main(["train", "--resume", str(ckpt_path), "--out", str(tmp_path / "out"), "--num-envs", "16"])
    err = capsys.readouterr().err.strip()
    return rc, err


def _elu(ckpt, block):
    block["activation"] = "elu"
    block["config"]["policy"]["activation"] = "elu"


def _narrow(ckpt, block):
    narrow = nn.Sequential(nn.Linear(12, 32), nn.ReLU(), nn.Linear(32, 6))
    state = {k: v for k, v in ckpt["model_state_dict"].items() if not k.startswith("actor.")}
    state.update({f"actor.{k}": v for k, v in narrow.state_dict().items()})
    ckpt["model_state_dict"] = state
    block["hidden_dims"] = [32]
    block["config"]["policy"]["actor_hidden_dims"] = [32]


def _no_config(ckpt, block):
    del block["config"]


def _unknown_key(ckpt, block):
    block["config"]["algorithm"]["lerning_rate"] = 1.0


def _bad_optimiser(ckpt, block):
    ckpt["optimizer_state_dict"] = {"state": {}, "param_groups": []}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_elu, "activation is 'elu'"),
        (_narrow, "not 12-64-64-6"),
        (_no_config, "has no 'config'"),
        (_unknown_key, "unknown configuration keys ['lerning_rate']"),
        (_bad_optimiser, "optimizer 'param_groups' must be a list of mappings"),
    ],
)
def test_bad_checkpoints_are_refused_in_one_line(tmp_path, checkpoint, capsys, edit, message):
    path = edited(checkpoint, tmp_path / "bad.pt", edit)
    rc, err = resume_cli(tmp_path, path, capsys)
    assert rc == 2 and message in err and "\n" not in err, err
    assert not (tmp_path / "out").exists()


def test_resume_into_the_same_directory_keeps_the_first_config(tmp_path):
    first = train(tiny(), tmp_path, command="first")
    before = (tmp_path / "config.json").read_text()
    last = train(tiny(), tmp_path, resume=first, command="second")
    assert last.name == "model_3.pt"
    assert (tmp_path / "config.json").read_text() == before
    second = json.loads((tmp_path / "config.1.json").read_text())
    assert second["command"] == "second" and second["resumed_from"] == str(first)


def test_nothing_of_another_run_is_overwritten(tmp_path):
    first = train(tiny(), tmp_path, command="first")
    with pytest.raises(RunDirError, match="already holds a training run"):
        train(tiny(), tmp_path, command="again")
    with pytest.raises(RunDirError, match="model_1.pt, which this run"):
        train(tiny(), tmp_path, resume=tmp_path / "model_0.pt", command="resume")
    assert train(tiny(), tmp_path, resume=first, command="resume").name == "model_3.pt"


def test_curriculum_progress_is_saved_and_resumed(tmp_path):
    env = EnvConfig(episode_length=10)
    grow = CurriculumConfig(start=0.3, step=0.05, promote_at=0.0, window=8)
    first = train(tiny(env=env, curriculum=grow), tmp_path / "a", command="test")
    saved = torch.load(first, weights_only=False)["infos"]["neuroflyer"]["curriculum"]
    assert saved["difficulty"] > 0.3 + 1e-9, saved
    # The resumed run never promotes, so it must fly at exactly the saved difficulty, not at 'start' again.
    hold = CurriculumConfig(start=0.3, step=0.05, promote_at=2.0, window=8)
    resumed = train(tiny(env=env, curriculum=hold), tmp_path / "b", resume=first, command="test")
    again = torch.load(resumed, weights_only=False)["infos"]["neuroflyer"]["curriculum"]
    assert again["difficulty"] == pytest.approx(saved["difficulty"])


def test_resuming_a_block_that_claims_relu_for_an_elu_config_is_refused(tmp_path, checkpoint):
    # Checkpoints of the old runner wrote "relu" whatever the policy was; the config says what was trained.
    def elu_config(ckpt, block):
        block["config"]["policy"]["activation"] = "elu"

    path = edited(checkpoint, tmp_path / "claims.pt", elu_config)
    with pytest.raises(CheckpointError, match="'elu'"):
        train(tiny(), tmp_path / "out", resume=path, command="test")
