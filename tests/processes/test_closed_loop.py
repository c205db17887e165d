"""The Lava closed loop: bit-exact against the emulator closed loop, the loihi2 refusal, and failures that
stop the runtime, name their cause, keep what was measured and leave no model process behind (the runner's
own failures, Ctrl-C and stop signals: tests/test_lava_runtime.py)."""

import dataclasses
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from lava_probe import live_children

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.lava_runtime import LavaRunError
from neuroflyer.models.actor import make_actor
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.recipe import PLAIN
from neuroflyer.netx.run_config import BackendUnavailable, LavaOptions, loihi2_available
from neuroflyer.processes.closed_loop import fly_lava_episodes


@pytest.fixture(scope="module")
def net_path(tmp_path_factory) -> Path:
    """A converted random actor: the closed loop's arithmetic does not care whether the policy is trained."""
    torch.manual_seed(0)
    obs = np.random.default_rng(0).normal(size=(256, 12))
    path = tmp_path_factory.mktemp("sdnn") / "actor.net"
    convert_actor(make_actor(), obs, path, PLAIN)
    return path


@pytest.fixture(scope="module")
def prerolled_path(tmp_path_factory) -> Path:
    """The same actor with the host's levers that shape its input and timing: saturation, dither, a pre-rolled
    start-up ramp."""
    torch.manual_seed(0)
    obs = np.random.default_rng(0).normal(size=(256, 12))
    path = tmp_path_factory.mktemp("sdnn") / "prerolled.net"
    cfg = PLAIN.replace(ramp_steps=3, preroll=True, dither=0.01, obs_limit=1.5, neuron_scales=True)
    convert_actor(make_actor(), obs, path, cfg)
    return path


def test_a_prerolled_file_matches_the_emulator_bit_for_bit(prerolled_path):
    cfg = dataclasses.replace(eval_env_config("random"), episode_length=6)
    lava = fly_lava_episodes("lava-cpu", prerolled_path, cfg, [3])[0]
    ref = fly(EmulatorController.from_file(prerolled_path, input_path="host"), cfg, [3])[0]
    assert np.array_equal(lava.actions, ref.actions), f"{np.abs(lava.actions - ref.actions).max()=}"
    # The host encoder saturated input messages at 16 bits here, where netx's Input block would not have.
    assert lava.counts["input_messages_saturated_16bit"] > 0 and lava.timing["input_path"] == "host"
    netx_path = fly(EmulatorController.from_file(prerolled_path, input_path="netx"), cfg, [3])[0]
    assert not np.array_equal(netx_path.actions, lava.actions), "the two input paths differ once it saturates"
    assert np.array_equal(lava.observations, ref.observations)
    assert np.ptp(lava.actions) > 0.01, "a constant action would make the comparison vacuous"
    assert lava.timing["lava_steps"] == 3 + 6 * 4  # the pre-roll, then K = 4 per control step


@pytest.mark.parametrize(
    ("task", "steps_per_control", "input_path"),
    [("undock", None, "netx"), ("random", 1, "host")],
    ids=["undock-K4-netx-input", "random-pipelined-host-input"],
)
def test_matches_emulator_bit_for_bit(net_path, task, steps_per_control, input_path):
    cfg = dataclasses.replace(eval_env_config(task), episode_length=12)
    options = LavaOptions(input_path=input_path)
    lava = fly_lava_episodes(options, net_path, cfg, [7], steps_per_control=steps_per_control)[0]
    ctl = EmulatorController.from_file(net_path, steps_per_control=steps_per_control, input_path=input_path)
    ref = fly(ctl, cfg, [7])[0]
    assert lava.actions.shape == (12, 6)
    assert np.array_equal(lava.actions, ref.actions), f"{np.abs(lava.actions - ref.actions).max()=}"
    assert np.array_equal(lava.observations, ref.observations)
    assert np.array_equal(lava.position_error_m, ref.position_error_m)
    assert np.array_equal(lava.orientation_error_deg, ref.orientation_error_deg)
    assert np.ptp(lava.actions) > 0.01, "a constant action would make the comparison vacuous"
    k = steps_per_control or 4
    assert lava.timing["lava_steps"] == 12 * k and lava.timing["ms_per_lava_step"] > 0
    assert {"saturated_observations", "saturated_actions", "output_overflows_24bit"} <= set(lava.counts)
    # The SigmaDelta model and the limit counts are the same whoever flew it (the Lava run's are a replay).
    for key in ("sigma_delta_model", "input_path", "limit_violations", "limit_violations_by_layer"):
        assert lava.counts[key] == ref.counts[key], key
    assert lava.counts["sigma_delta_model"] == "chip" == lava.timing["sigma_delta_model"]
    assert lava.timing["input_path"] == input_path


@pytest.mark.skipif(loihi2_available(), reason="lava-loihi is installed here")
def test_loihi2_refused_before_anything_is_built(net_path, monkeypatch):
    def no_network(*args, **kwargs):
        raise AssertionError("a netx Network was built for a backend that cannot run")

    monkeypatch.setattr("lava.lib.dl.netx.hdf5.Network", no_network)
    with pytest.raises(BackendUnavailable, match="lava-loihi") as info:
        fly_lava_episodes("loihi2", net_path, eval_env_config("undock"), [0])
    assert "INRC" in str(info.value) and "--backend lava-cpu" in str(info.value)
    with pytest.raises(ValueError, match="unknown Lava backend"):
        fly_lava_episodes("loihi3", net_path, eval_env_config("undock"), [0])


def test_bad_netx_file_rejected_before_lava(tmp_path):
    bad = tmp_path / "notes.net"
    bad.write_text("not a network")
    before = mp.active_children()
    with pytest.raises(NetxError, match="not an HDF5 file"):
        fly_lava_episodes("lava-cpu", bad, eval_env_config("undock"), [0])
    with pytest.raises(NetxError, match="does not exist"):
        fly_lava_episodes("lava-cpu", tmp_path / "missing.net", eval_env_config("undock"), [0])
    assert mp.active_children() == before


def test_simulation_blow_up_stops_cleanly_and_keeps_the_partial_episode(net_path):
    # Thrust a billion times too strong: MuJoCo diverges within the first control step.
    cfg = dataclasses.replace(eval_env_config("undock", thrust_scale=1e9), episode_length=20)
    start = time.perf_counter()
    with pytest.raises(LavaRunError) as info:
        fly_lava_episodes("lava-cpu", net_path, cfg, [0, 1])
    err = info.value
    assert err.cause_type == "SimulationDiverged" and "diverged" in err.cause_message, str(err)
    assert "diverged" in str(err) and "seed 0" in str(err), "the message must name the original cause"
    assert "SimulationDiverged" in err.child_traceback
    assert err.partial is not None and len(err.partial.actions) == 1, "the step that diverged is recorded"
    assert err.episodes == [err.partial]
    assert live_children() == [], "model processes outlived the failed run"
    assert time.perf_counter() - start < 30, "cleanup must not wait out timeouts"


@pytest.mark.slow
@pytest.mark.parametrize("task", ["undock", "random"])
def test_full_episode_bit_for_bit(net_path, task):
    path = DEFAULT_NET if DEFAULT_NET.exists() else net_path
    cfg = eval_env_config(task)
    lava = fly_lava_episodes("lava-cpu", path, cfg, [3])[0]
    ref = fly(EmulatorController.from_file(path, input_path="host"), cfg, [3])[0]
    assert lava.actions.shape == (cfg.episode_length, 6)
    assert np.array_equal(lava.actions, ref.actions), f"{np.abs(lava.actions - ref.actions).max()=}"
    assert np.array_equal(lava.position_error_m, ref.position_error_m)
