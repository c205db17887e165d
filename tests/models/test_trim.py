"""The trim: the actor's output at the goal at rest becomes zero, everything else moves by that constant."""

import pytest
import torch

from neuroflyer.models.actor import CheckpointError, load_policy
from neuroflyer.models.shipped import DEFAULT_POLICY
from neuroflyer.models.trim import LAST_BIAS, trim_checkpoint


@pytest.fixture
def untrimmed(tmp_path):
    """The shipped checkpoint as training leaves one: no trim record, an output of a few % at the goal."""
    ckpt = torch.load(DEFAULT_POLICY, map_location="cpu", weights_only=False)
    ckpt["infos"]["neuroflyer"].pop("trim", None)
    ckpt["model_state_dict"][LAST_BIAS] = ckpt["model_state_dict"][LAST_BIAS] + torch.linspace(-0.03, 0.03, 6)
    path = tmp_path / "untrimmed.pt"
    torch.save(ckpt, path)
    return path


def test_the_trimmed_actor_commands_nothing_at_the_goal(untrimmed, tmp_path):
    dst = tmp_path / "trimmed.pt"
    removed = trim_checkpoint(untrimmed, dst)
    before, after = load_policy(untrimmed).actor, load_policy(dst).actor
    zero = torch.zeros(1, 12)
    obs = torch.randn(50, 12, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        torch.testing.assert_close(removed, before(zero)[0])
        assert removed.abs().max() > 0.02
        torch.testing.assert_close(after(zero), torch.zeros(1, 6), atol=1e-7, rtol=0)
        torch.testing.assert_close(after(obs), before(obs) - removed, atol=1e-6, rtol=0)
    info = torch.load(dst, weights_only=False)["infos"]["neuroflyer"]["trim"]
    assert info["removed_output"] == pytest.approx(removed.tolist())
    with pytest.raises(CheckpointError, match="already trimmed"):
        trim_checkpoint(dst, tmp_path / "twice.pt")


def test_the_shipped_policy_is_trimmed():
    with torch.no_grad():
        out = load_policy(DEFAULT_POLICY).actor(torch.zeros(1, 12))
    torch.testing.assert_close(out, torch.zeros(1, 6), atol=1e-7, rtol=0)


def test_bias_for_is_the_trim_of_both_the_actor_and_the_sdnn(untrimmed):
    import numpy as np

    from neuroflyer.models.trim import bias_for

    bias = torch.load(untrimmed, weights_only=False)["model_state_dict"][LAST_BIAS]
    out = bias + torch.linspace(0.01, 0.02, 6)  # an output at the goal
    assert torch.equal(bias_for(0.0, out - bias), bias - out)  # the actor: target 0, scale 1
    raw, scale, target = np.array([0.5, -1.0]), np.array([2.0, 4.0]), np.array([0.1, 0.0])
    b = bias_for(target, raw, scale)  # the SDNN: the ANN's action, the output scale
    np.testing.assert_allclose(raw / scale + b, target, atol=1e-15)


def test_train_writes_the_trimmed_policy(untrimmed, tmp_path, monkeypatch, capsys):
    import shutil

    from neuroflyer.apps import train as train_app

    out = tmp_path / "run"
    out.mkdir()
    last = shutil.copy(untrimmed, out / "model_9.pt")
    monkeypatch.setattr("neuroflyer.train.runner.train", lambda cfg, out_dir, resume=None, **_: last)
    import argparse

    parser = argparse.ArgumentParser()
    train_app.configure(parser)
    assert train_app.run(parser.parse_args(["--out", str(out), "--iterations", "1"])) == 0
    assert f"trimmed policy: {out / 'policy.pt'}" in capsys.readouterr().out
    policy = load_policy(out / "policy.pt").actor
    with torch.no_grad():
        torch.testing.assert_close(policy(torch.zeros(1, 12)), torch.zeros(1, 6), atol=1e-7, rtol=0)
