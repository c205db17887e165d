"""The activity replay feeds the network as the flight did (start-up ramp included), so its counts are the
flight's: replaying the shipped SDNN's own emulator flight reproduces every action."""

import dataclasses

import numpy as np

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


def test_the_series_holds_each_control_steps_own_lava_steps():
    """Pre-rolled, the first control step runs P + K Lava steps; the series keeps its last K, in place."""
    from neuroflyer.netx.emulator import Emulator

    codec = read_metadata(DEFAULT_NET).codec
    clock = codec.clock
    assert clock.preroll_steps > 0, "the case this checks: a pre-rolled file"
    cfg = dataclasses.replace(eval_env_config("random"), episode_length=6)
    episode = fly(EmulatorController.from_file(DEFAULT_NET), cfg, [100001])[0]
    series = sdnn_activity(DEFAULT_NET, episode.observations, episode.actions, 4)[
        "synops_per_lava_step_series"
    ]
    # The reference: the emulator's counts read after every Lava step of the flight, by the clock.
    em = EmulatorController.from_file(DEFAULT_NET).emulator
    em.reset()
    totals = []
    for obs in episode.observations:
        for x in em.control_inputs(obs[None]):
            em.step(x)
            c = em.counts()
            totals.append(round(float(c.synops.sum()) * c.inferences))
    per_step = np.diff([0, *totals])
    assert len(per_step) == clock.episode_steps(6) and isinstance(em, Emulator)
    np.testing.assert_array_equal(series, per_step[clock.preroll_steps :])
    assert series.sum() > 0
