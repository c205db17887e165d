"""The chip's input path on the CPU over held-out seeds: ``lava-cpu`` with the host encoder (the default) flies the
shipped SDNN bit for bit as the emulator does, on 20 seeds of each task from seed 100000 (never trained or tuned
on), and its figures stay within 1 % of those of netx's in-graph Input block (the path ``lava-cpu`` flew before).

One Lava episode takes about 13 s on one core, so this is a slow test (``-m slow -s`` prints the figures)."""

import numpy as np
import pytest

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.processes.closed_loop import fly_lava_episodes

SEEDS = list(range(100_000, 100_020))


def figures(episodes) -> dict:
    return {
        "final_position_cm_median": 100 * float(np.median([e.final_position_m for e in episodes])),
        "final_orientation_deg_median": float(np.median([e.final_orientation_deg for e in episodes])),
        "rmse_position_cm_mean": 100 * float(np.mean([e.rmse_position_m for e in episodes])),
        "success_rate": float(np.mean([e.success for e in episodes])),
    }


@pytest.mark.slow
@pytest.mark.parametrize("task", ["undock", "random"])
def test_host_input_matches_the_emulator_on_held_out_seeds(task):
    cfg = eval_env_config(task)
    lava = fly_lava_episodes("lava-cpu", DEFAULT_NET, cfg, SEEDS, progress=print)
    host = fly(EmulatorController.from_file(DEFAULT_NET, len(SEEDS), input_path="host"), cfg, SEEDS)
    netx = fly(EmulatorController.from_file(DEFAULT_NET, len(SEEDS), input_path="netx"), cfg, SEEDS)
    for a, b in zip(lava, host, strict=True):
        assert a.timing["input_path"] == "host"
        assert np.array_equal(a.actions, b.actions), f"seed {a.seed}: {np.abs(a.actions - b.actions).max()}"
        assert np.array_equal(a.position_error_m, b.position_error_m), f"seed {a.seed}"
    saturated = sum(e.counts["input_messages_saturated_16bit"] for e in lava)
    after, before = figures(lava), figures(netx)
    print(f"{task}: 16-bit input saturations {saturated}; before (netx input) {before}; after (host) {after}")
    for key, value in before.items():
        assert after[key] == pytest.approx(value, rel=0.01, abs=1e-9), key
