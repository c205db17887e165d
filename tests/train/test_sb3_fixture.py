"""``python -m neuroflyer.train.sb3_fixture`` writes SB3's zip and the actor file it reads back to."""

import pytest
import torch

from neuroflyer.models.gym_actor import load_gym_actor
from neuroflyer.models.sb3_actor import read_sb3_actor
from neuroflyer.train.sb3_fixture import LEARNING_STARTS, NET_ARCH, main

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is in the dev group")


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_a_short_run_writes_the_zip_and_its_actor_file(tmp_path, algo):
    steps = 200  # random actions only (below LEARNING_STARTS): the file layout is what is checked
    assert steps < LEARNING_STARTS
    argv = ["--algo", algo, "--env", "Hopper-v4", "--steps", str(steps), "--seed", "3"]
    argv += ["--out", str(tmp_path / "m.zip"), "--export", str(tmp_path / "a.pt")]
    threads = torch.get_num_threads()
    try:
        assert main(argv) == 0
    finally:
        torch.set_num_threads(threads)
    sb3 = read_sb3_actor(tmp_path / "m.zip")
    actor, info = load_gym_actor(tmp_path / "a.pt")
    assert sb3.algo == algo and info["hidden_dims"] == list(NET_ARCH) and info["seed"] == 3
    assert info["steps"] == steps and "--algo " + algo in info["command"] and info["env"] == "Hopper-v4"
    obs = torch.randn(8, 11)
    with torch.no_grad():
        torch.testing.assert_close(actor(obs), sb3.actor(obs), rtol=0, atol=0)
    with pytest.raises(SystemExit):  # never overwrites
        main(argv)
