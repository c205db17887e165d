"""The activity replay feeds the network as the flight did (start-up ramp included), so its counts are the
flight's: replaying the shipped SDNN's own emulator flight reproduces every action."""

import dataclasses

from neuroflyer.apps.report.activity import sdnn_activity
from neuroflyer.envs import eval_env_config, fly
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.metadata import read_metadata


def test_replay_of_a_ramped_flight_matches_its_actions():
    assert read_metadata(DEFAULT_NET).codec.ramp_steps > 0, "the case this checks: a file with a ramp"
    cfg = dataclasses.replace(eval_env_config("random"), episode_length=12)
    episode = fly(EmulatorController.from_file(DEFAULT_NET), cfg, [100000])[0]
    replay = sdnn_activity(DEFAULT_NET, episode.observations, episode.actions, 4)
    assert replay["replay_actions_match"]
    assert replay["synops_per_lava_step"] > 0
