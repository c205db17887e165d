import pytest
import torch
from torch import nn

from neuroflyer.models.actor import CheckpointError, describe_actor, fold_normalizer, load_policy, make_actor
from neuroflyer.models.shipped import DEFAULT_POLICY


def test_folding_the_normaliser_keeps_the_function():
    torch.manual_seed(0)
    actor = make_actor()
    mean, std = torch.randn(12), torch.rand(12) + 0.5
    x = torch.randn(32, 12)
    expected = actor((x - mean) / std)
    fold_normalizer(actor, mean, std)
    torch.testing.assert_close(actor(x), expected, atol=1e-5, rtol=1e-5)


def _save(path, actor, block=None):
    ckpt = {"model_state_dict": {f"actor.{k}": v for k, v in actor.state_dict().items()}}
    if block is not None:
        ckpt["infos"] = {"neuroflyer": block}
    torch.save(ckpt, path)
    return path


def test_a_checkpoint_that_does_not_record_its_activation_is_refused(tmp_path):
    # Stock rsl-rl's actor: the same layers and keys as ours, but ELU. Its weights cannot tell; nothing else does.
    elu = nn.Sequential(nn.Linear(12, 64), nn.ELU(), nn.Linear(64, 64), nn.ELU(), nn.Linear(64, 6))
    with pytest.raises(CheckpointError, match="does not say which activation.*stock rsl-rl trains ELU"):
        load_policy(_save(tmp_path / "stock.pt", elu))
    with pytest.raises(CheckpointError, match="does not say which activation"):
        load_policy(_save(tmp_path / "bare_block.pt", elu, block={"command": "x"}))


def test_the_trained_config_is_believed_over_the_blocks_label(tmp_path):
    block = {"activation": "relu", "config": {"policy": {"activation": "elu"}}}
    with pytest.raises(CheckpointError, match="'elu'"):
        load_policy(_save(tmp_path / "claims.pt", make_actor(), block))
    actor = make_actor()
    loaded = load_policy(_save(tmp_path / "ok.pt", actor, {"activation": "relu"})).actor
    x = torch.randn(8, 12)
    torch.testing.assert_close(loaded(x), actor(x), rtol=0, atol=0)  # the saved weights, not fresh ones


def test_describe_actor_reads_the_network_itself():
    assert describe_actor(make_actor()) == {
        "activation": "relu",
        "obs_dim": 12,
        "hidden_dims": [64, 64],
        "action_dim": 6,
    }
    elu = nn.Sequential(nn.Linear(12, 32), nn.ELU(), nn.Linear(32, 6))
    assert describe_actor(elu) == {"activation": "elu", "obs_dim": 12, "hidden_dims": [32], "action_dim": 6}


def test_the_shipped_policy_keeps_its_block():
    info = load_policy(DEFAULT_POLICY).info
    assert (info["activation"], info["hidden_dims"], info["iteration"]) == ("relu", [64, 64], 799)
