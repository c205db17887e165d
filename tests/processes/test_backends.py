"""Every batched backend's name builds a controller of the one protocol; the others are refused by name."""

import numpy as np
import pytest

from neuroflyer.envs import Controller, eval_env_config, fly
from neuroflyer.models.actor import ActorController
from neuroflyer.models.pd import PDController
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.processes.backends import BATCHED_BACKENDS, fly_episodes, make_controller


def test_each_batched_backend_is_a_controller_beside_what_it_controls():
    cfg = eval_env_config("undock", episode_length=5)
    built = {name: make_controller(name, None, 2, cfg) for name in BATCHED_BACKENDS}
    assert [type(c) for c in built.values()] == [PDController, ActorController, EmulatorController]
    for controller in built.values():
        assert isinstance(controller, Controller)
        controller.reset()
        assert controller(np.zeros((2, 12))).shape == (2, 6)


def test_fly_episodes_flies_a_batched_backend_as_fly_does():
    cfg = eval_env_config("random", episode_length=8)
    direct = fly(PDController(cfg), cfg, [3, 4])
    via = fly_episodes("pd", cfg, [3, 4])
    for a, b in zip(direct, via, strict=True):
        np.testing.assert_array_equal(a.actions, b.actions)


def test_a_lava_backend_is_no_controller():
    with pytest.raises(ValueError, match="not batched"):
        make_controller("lava-cpu", None, 1, eval_env_config("undock"))
