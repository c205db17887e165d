"""The actor file of ``train --env`` (plain tensors, read with weights_only=True) and the 8-bit-weight floor."""

import pickle

import pytest
import torch

from neuroflyer.models.checkpoint_state import CheckpointError
from neuroflyer.models.gym_actor import load_gym_actor, make_mlp, save_gym_actor
from neuroflyer.models.weight_floor import LEVELS, eight_bit_weights

INFO = {"activation": "relu", "obs_dim": 5, "hidden_dims": [7, 6], "action_dim": 2, "env": "X-v0"}


def test_an_actor_file_round_trips(tmp_path):
    torch.manual_seed(0)
    actor = make_mlp(5, [7, 6], 2)
    save_gym_actor(actor, tmp_path / "a.pt", INFO)
    loaded, info = load_gym_actor(tmp_path / "a.pt")
    x = torch.randn(4, 5)
    assert torch.equal(loaded(x), actor(x)) and info == INFO


class Payload:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_a_file_with_code_in_it_is_refused_unrun(tmp_path, capsys):
    path = tmp_path / "evil.pt"
    torch.save({"actor_state_dict": {}, "neuroflyer": INFO, "x": Payload()}, path, pickle_module=pickle)
    with pytest.raises(CheckpointError, match="not a readable actor file"):
        load_gym_actor(path)
    assert "must never run" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("change", "message"),
    [({"activation": "elu"}, "activation is 'elu'"), ({"hidden_dims": [8, 6]}, "do not match its sizes")],
)
def test_a_file_that_does_not_describe_its_actor_is_refused(tmp_path, change, message):
    save_gym_actor(make_mlp(5, [7, 6], 2), tmp_path / "a.pt", {**INFO, **change})
    with pytest.raises(CheckpointError, match=message):
        load_gym_actor(tmp_path / "a.pt")


def test_eight_bit_weights_round_each_row_to_its_own_scale():
    torch.manual_seed(1)
    actor = make_mlp(5, [7], 2)
    with torch.no_grad():
        actor[0].weight[0] *= (
            100  # one row far larger than the rest: a per-layer scale would flatten the others
        )
    before = [p.clone() for p in actor.parameters()]
    floor = eight_bit_weights(actor)
    assert all(
        torch.equal(a, b) for a, b in zip(actor.parameters(), before, strict=True)
    )  # the original kept
    for layer, rounded in ((actor[0], floor[0]), (actor[2], floor[2])):
        w, q = layer.weight, rounded.weight
        scale = w.abs().amax(dim=1, keepdim=True) / LEVELS
        steps = q / scale
        assert torch.allclose(steps, steps.round(), atol=1e-4) and steps.abs().max() <= LEVELS + 1e-4
        assert ((q - w).abs() <= scale / 2 + 1e-7).all()
        assert torch.equal(rounded.bias, layer.bias)
    assert (floor[0].weight[1:] != 0).any()
