"""The closed loop with the SDNN process's one-process model against netx's blocks (the reference): identical
actions, observations and activity counts, on both input paths and both SigmaDelta models; over 20 held-out seeds
of both tasks in the slow run (``-m slow -s`` prints the time)."""

import dataclasses
import time

import numpy as np
import pytest

from neuroflyer.envs import eval_env_config
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.run_config import LavaOptions
from neuroflyer.processes.closed_loop import fly_lava_episodes

HELD_OUT = 100_000
"""The first held-out seed (never trained or tuned on)."""


def assert_same_flights(one, netx) -> None:
    for a, b in zip(one, netx, strict=True):
        assert a.timing["sdnn_model"] == "one-process" and b.timing["sdnn_model"] == "netx"
        assert np.array_equal(a.actions, b.actions), f"seed {a.seed}: {np.abs(a.actions - b.actions).max()}"
        assert np.array_equal(a.observations, b.observations), f"seed {a.seed}"
        assert np.array_equal(a.position_error_m, b.position_error_m), f"seed {a.seed}"
        assert a.counts == b.counts, f"seed {a.seed}: {a.counts} != {b.counts}"


@pytest.mark.parametrize(
    ("task", "input_path", "sigma_delta"), [("undock", "host", "chip"), ("random", "netx", "corrected")]
)
def test_one_process_flies_as_netx_does(task, input_path, sigma_delta):
    cfg = dataclasses.replace(eval_env_config(task), episode_length=8)
    fly = {
        model: fly_lava_episodes(
            LavaOptions(input_path=input_path, sigma_delta=sigma_delta, sdnn_model=model),
            DEFAULT_NET,
            cfg,
            [HELD_OUT],
        )
        for model in ("one-process", "netx")
    }
    assert_same_flights(fly["one-process"], fly["netx"])
    episode = fly["one-process"][0]
    assert episode.timing["input_path"] == input_path and episode.counts["sigma_delta_model"] == sigma_delta
    assert np.ptp(episode.actions) > 0.01, "a constant action would make the comparison vacuous"


@pytest.mark.slow
@pytest.mark.parametrize("task", ["undock", "random"])
def test_one_process_flies_as_netx_does_on_20_held_out_seeds(task):
    cfg, seeds = eval_env_config(task), list(range(HELD_OUT, HELD_OUT + 20))
    start = time.perf_counter()
    one = fly_lava_episodes(LavaOptions(sdnn_model="one-process"), DEFAULT_NET, cfg, seeds)
    middle = time.perf_counter()
    netx = fly_lava_episodes(LavaOptions(sdnn_model="netx"), DEFAULT_NET, cfg, seeds)
    print(
        f"{task}: 20 held-out seeds, one-process {middle - start:.0f} s, netx {time.perf_counter() - middle:.0f} s"
    )
    assert_same_flights(one, netx)
    assert min(np.ptp(e.actions) for e in one) > 0.01, "a constant action would make the comparison vacuous"
    # The undock's goal is fixed; each random seed draws its own goal, so its episode is its own.
    assert len({e.actions.tobytes() for e in one}) == (20 if task == "random" else 1)


@pytest.mark.parametrize(("task", "input_path"), [("undock", "host"), ("random", "netx")])
def test_the_emulator_flies_as_netxs_blocks_do(task, input_path):
    """The README's results row: the emulator against lava-dl's own blocks, not against the one-process model
    that wraps it."""
    from neuroflyer.envs import fly
    from neuroflyer.netx.emulator_controller import EmulatorController

    cfg = dataclasses.replace(eval_env_config(task), episode_length=8)
    netx = fly_lava_episodes(
        "lava-cpu", DEFAULT_NET, cfg, [HELD_OUT], input_path=input_path, sdnn_model="netx"
    )[0]
    emulator = fly(EmulatorController.from_file(DEFAULT_NET, input_path=input_path), cfg, [HELD_OUT])[0]
    assert netx.timing["sdnn_model"] == "netx"
    assert np.array_equal(emulator.actions, netx.actions), f"{np.abs(emulator.actions - netx.actions).max()}"
    assert np.array_equal(emulator.observations, netx.observations)
    assert np.ptp(netx.actions) > 0.01, "a constant action would make the comparison vacuous"
