"""The fault-injecting SDNN model in the Lava closed loop against the emulator's faulty controller, bit for bit."""

import dataclasses

import numpy as np

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx import faults as F
from neuroflyer.netx.fault_controller import FaultController, Mitigations
from neuroflyer.processes.sdnn_faults import fly_faulty_lava_episode, weight_scrub_schedule

SPECS = [
    F.FaultSpec("state", 6),
    F.FaultSpec("weight", 40),
    F.FaultSpec("threshold", 4),
    F.FaultSpec("drop", 0.05),
    F.FaultSpec("dead", 0.03),
    F.FaultSpec("stuck", 0.02, value=0.5),
]


def test_one_schedule_flies_alike_in_lava_and_the_emulator():
    cfg = dataclasses.replace(eval_env_config("random"), episode_length=6)
    seed = 100003
    mitigations = Mitigations(weight_scrub_s=0.2)  # a rewrite every 2 control steps, in both
    controller = FaultController(DEFAULT_NET, [seed], SPECS, 7, mitigations, episode_length=6)
    ref = fly(controller, cfg, [seed])[0]
    schedule = controller.schedule_of(seed)
    kinds = set(F.KINDS[k] for k in schedule.events["kind"])
    assert {"weight", "threshold", "drop", "dead", "stuck"} <= kinds and kinds & {"act", "sigma"}
    scrubbed = weight_scrub_schedule(schedule, controller.codec, mitigations.weight_scrub_steps())
    assert scrubbed.kind("rewrite").size == 2  # before control steps 2 and 4
    lava = fly_faulty_lava_episode(DEFAULT_NET, cfg, seed, scrubbed)
    assert np.array_equal(lava.actions, ref.actions), f"{np.abs(lava.actions - ref.actions).max()=}"
    clean = fly(FaultController(DEFAULT_NET, [seed], [], episode_length=6), cfg, [seed])[0]
    assert not np.array_equal(clean.actions, ref.actions), "the faults must change the flight"
