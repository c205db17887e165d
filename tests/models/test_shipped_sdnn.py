"""The shipped SDNN (models/policies/astrobee_sdnn.net) flies the undock in Lava to the figure its README
documents, with the chip's SigmaDelta arithmetic and the host's pre-rolled ramp and dither, and the
emulator flies it the same to the last bit."""

import numpy as np

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.processes.closed_loop import fly_lava_episodes

UNDOCK_FINAL_POSITION_M = 0.000571
"""models/policies/README.md: the shipped SDNN ends the undock 0.057 cm and 0.020 deg from the goal."""
UNDOCK_FINAL_ORIENTATION_DEG = 0.0197


def test_shipped_sdnn_flies_the_undock_to_its_documented_figure_in_lava():
    cfg = eval_env_config("undock")
    lava = fly_lava_episodes("lava-cpu", DEFAULT_NET, cfg, [0])[0]
    assert lava.success and lava.counts["sigma_delta_model"] == "chip"
    assert abs(lava.final_position_m - UNDOCK_FINAL_POSITION_M) < 5e-6
    assert abs(lava.final_orientation_deg - UNDOCK_FINAL_ORIENTATION_DEG) < 5e-4
    emulated = fly(EmulatorController.from_file(DEFAULT_NET, input_path="host"), cfg, [0])[0]
    np.testing.assert_array_equal(lava.actions, emulated.actions)
