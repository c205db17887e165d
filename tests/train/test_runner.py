import pytest
import torch

from neuroflyer.models.actor import CheckpointError, load_policy
from neuroflyer.train.config import PolicyConfig, TrainConfig
from neuroflyer.train.runner import train


def tiny(**kw):
    return TrainConfig(num_envs=16, iterations=2, num_steps_per_env=8, save_interval=1, torch_threads=1, **kw)


def test_tiny_run_writes_checkpoints_and_resumes(tmp_path):
    last = train(tiny(), tmp_path / "a", command="test")
    assert last.name == "model_1.pt" and last.is_file()
    assert (tmp_path / "a" / "config.json").is_file()
    policy = load_policy(last)
    assert [m.__class__.__name__ for m in policy.actor] == ["Linear", "ReLU", "Linear", "ReLU", "Linear"]
    assert policy.actor(torch.zeros(1, 12)).shape == (1, 6)
    assert policy.info["config"]["seed"] == 1
    resumed = train(tiny(), tmp_path / "b", resume=last, command="test")
    assert resumed.name == "model_3.pt"
    assert torch.load(resumed, weights_only=False)["iter"] == 3


def test_resume_with_another_network_is_refused(tmp_path):
    last = train(tiny(), tmp_path / "a", command="test")
    other = tiny(policy=PolicyConfig(critic_hidden_dims=[32]))
    with pytest.raises(CheckpointError, match="policy"):
        train(other, tmp_path / "b", resume=last)


def test_bad_checkpoints_are_named(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_policy(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_policy(junk)
    elu = tmp_path / "elu.pt"
    last = train(tiny(), tmp_path / "a", command="test")
    ckpt = torch.load(last, weights_only=False)
    ckpt["infos"]["neuroflyer"]["activation"] = "elu"
    torch.save(ckpt, elu)
    with pytest.raises(CheckpointError, match="elu"):
        load_policy(elu)
    wide = tmp_path / "wide.pt"
    ckpt["infos"]["neuroflyer"]["activation"] = "relu"
    ckpt["model_state_dict"]["actor.0.weight"] = torch.zeros(128, 12)
    torch.save(ckpt, wide)
    with pytest.raises(CheckpointError, match="12-64-64-6"):
        load_policy(wide)


def test_ctrl_c_saves_a_checkpoint_before_it_stops(tmp_path, monkeypatch):
    from neuroflyer.train.vec_env import AstrobeeVecEnv

    real_step = AstrobeeVecEnv.step
    calls = {"n": 0}

    def step_then_interrupt(self, actions):
        calls["n"] += 1
        if calls["n"] == 8 * 3 + 2:  # inside the fourth iteration
            raise KeyboardInterrupt
        return real_step(self, actions)

    monkeypatch.setattr(AstrobeeVecEnv, "step", step_then_interrupt)
    cfg = TrainConfig(num_envs=16, iterations=10, num_steps_per_env=8, save_interval=100, torch_threads=1)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path, command="test")
    saved = sorted(p.name for p in tmp_path.glob("model_*.pt"))
    assert saved == ["model_0.pt", "model_2.pt"], saved
    assert load_policy(tmp_path / "model_2.pt").info["iteration"] == 2


def test_the_saved_block_describes_the_policy_actually_trained(tmp_path):
    from neuroflyer.envs import EnvConfig
    from neuroflyer.train.runner import AstrobeeRunner
    from neuroflyer.train.vec_env import AstrobeeVecEnv

    cfg = tiny(policy=PolicyConfig(activation="elu", actor_hidden_dims=[32]))
    env = AstrobeeVecEnv(EnvConfig(), num_envs=2)
    block = AstrobeeRunner(env, cfg, tmp_path, "test").block()
    env.close()
    assert (block["activation"], block["hidden_dims"]) == ("elu", [32])
    with pytest.raises(ValueError, match="actor must be relu"):
        train(cfg, tmp_path / "run", command="test")
