"""``neuroflyer train --env``: a tiny run writes checkpoints and an actor that load with weights_only=True, the
actor being the trained policy's mean with the observation normaliser folded in."""

import numpy as np
import pytest
import torch

from neuroflyer.apps.cli import main
from neuroflyer.models.gym_actor import load_gym_actor, make_mlp
from neuroflyer.train.gym_config import GymTrainConfig
from neuroflyer.train.gym_vec_env import GymVecEnv

TINY = ["--iterations", "2", "--num-envs", "2", "--steps-per-env", "16", "--torch-threads", "1"]


def test_train_env_smoke(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--env", "Hopper-v4", "--seed", "3", "--out", str(out), *TINY]) == 0
    assert f"actor: {out / 'actor.pt'}" in capsys.readouterr().out
    actor, info = load_gym_actor(out / "actor.pt")
    assert (info["env"], info["obs_dim"], info["action_dim"], info["seed"]) == ("Hopper-v4", 11, 3, 3)
    assert "train --env Hopper-v4" in info["command"]

    ckpt = torch.load(out / "model_1.pt", map_location="cpu", weights_only=True)
    policy = make_mlp(11, info["hidden_dims"], 3)
    policy.load_state_dict({k[6:]: v for k, v in ckpt["model_state_dict"].items() if k.startswith("actor.")})
    norm = ckpt["obs_norm_state_dict"]
    assert norm["count"] > 0  # the normaliser did learn the observations' scales
    obs = torch.as_tensor(np.random.default_rng(0).normal(0, 2, (64, 11)), dtype=torch.float32)
    with torch.no_grad():
        expected = policy((obs - norm["_mean"]) / (norm["_std"] + 1e-2))
        np.testing.assert_allclose(actor(obs).numpy(), expected.numpy(), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--env", "NoSuchTask-v0"], "neuroflyer train: Gymnasium environment 'NoSuchTask-v0'"),
        (["--env", "CartPole-v1"], "neuroflyer train: CartPole-v1: its action_space must be a flat Box"),
        (
            ["--env", "Hopper-v4", "--no-curriculum"],
            "neuroflyer train: --no-curriculum is an Astrobee option",
        ),
        *[
            (["--env", "Hopper-v4", *flag], f"neuroflyer train: {flag[0]} is an Astrobee option")
            for flag in (["--mass-scale", "1.2"], ["--action-delay", "1"], ["--resume", "x.pt"])
        ],
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *args, *TINY]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(message) and "\n" not in err, err
    assert not out.exists()


def test_the_vec_env_resets_ended_episodes_and_marks_time_outs():
    env = GymVecEnv("Hopper-v4", num_envs=2, seed=0)
    obs, extras = env.get_observations()
    assert obs.shape == (2, 11) and extras == {"observations": {}}
    ended = 0
    for _ in range(60):  # full-strength actions topple the hopper well inside 60 steps
        obs, rewards, dones, extras = env.step(torch.ones(2, 3))
        ended += int(dones.sum())
        assert not extras["time_outs"].any()
    assert ended >= 2 and obs.shape == (2, 11)
    env.close()


def test_a_config_with_a_non_relu_actor_is_refused():
    from neuroflyer.train.config import ConfigError

    cfg = GymTrainConfig()
    cfg.policy.activation = "elu"
    with pytest.raises(ConfigError, match="relu"):
        cfg.validate()
