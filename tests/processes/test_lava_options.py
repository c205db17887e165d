"""The Lava run options travel as one ``LavaOptions``, checked when made; ``fly`` flies a policy's own options;
and a flight reads its netx file once in the parent process."""

import dataclasses
import math

import h5py
import numpy as np
import pytest

import neuroflyer as nf
from neuroflyer.apps.lava_args import lava_options
from neuroflyer.envs import eval_env_config
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.run_config import LavaOptions
from neuroflyer.processes import closed_loop

SEED = 100000


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"backend": "loihi3"}, "unknown Lava backend"),
        ({"sigma_delta": "exact"}, "SigmaDelta"),
        ({"input_path": "wire"}, "unknown input path"),
        ({"sdnn_model": "fused"}, "unknown SDNN model"),
        ({"backend": "loihi2", "input_path": "netx"}, "on Loihi 2 the host encodes"),
        ({"backend": "loihi2", "sdnn_model": "one-process"}, "CPU model"),
        ({"backend": "loihi2", "sigma_delta": "corrected"}, "Loihi 2 runs its own arithmetic"),
        ({"stall_s": 0}, "stall timeout"),
        ({"stall_s": -1.0}, "stall timeout"),
        ({"stall_s": math.nan}, "stall timeout"),
        ({"stall_s": True}, "stall timeout"),
    ],
)
def test_options_no_run_can_take_are_refused_when_made(changes, match):
    with pytest.raises(NetxError, match=match):
        LavaOptions(**changes)


def test_options_resolve_the_backends_own_model_and_move_between_backends():
    cpu = LavaOptions(stall_s=None)
    assert cpu.model == "one-process" and cpu.on("loihi2").model == "netx"  # None: each backend's own
    assert cpu.on("loihi2").stall_s is None and cpu.on("loihi2").backend == "loihi2"
    with pytest.raises(NetxError, match="on Loihi 2 the host encodes"):
        LavaOptions(input_path="netx").on("loihi2")
    assert LavaOptions(sdnn_model="netx").timing() == {
        "sigma_delta_model": "chip",
        "input_path": "host",
        "sdnn_model": "netx",
    }


def test_the_command_line_options_are_checked_for_every_lava_backend():
    import argparse

    args = argparse.Namespace(input_path="netx", sdnn_model=None, stall_timeout=5.0)
    assert lava_options(args, ["emulator", "lava-cpu"]) == LavaOptions(input_path="netx", stall_s=5.0)
    with pytest.raises(NetxError, match="on Loihi 2 the host encodes"):
        lava_options(args, ["lava-cpu", "loihi2"])
    assert lava_options(argparse.Namespace(), []) == LavaOptions()  # a command without the options


def test_fly_flies_the_policys_input_path_and_the_sdnn_model_given(monkeypatch):
    """Issue 27: ``fly(policy, backend="lava-cpu")`` flew Lava on ``host`` whatever the policy's input path."""
    graphs = []
    build = closed_loop.build_graph

    def recording(*args, **kwargs):
        graphs.append(build(*args, **kwargs))
        return graphs[-1]

    monkeypatch.setattr(closed_loop, "build_graph", recording)
    policy = nf.SdnnPolicy.load(DEFAULT_NET, input_path="netx")
    lava = nf.fly(policy, "undock", [SEED], backend="lava-cpu", steps=8)[0]
    (graph,) = graphs
    assert graph.net.proc_params["skip_layers"] == 0, "netx's Input block must stay in the graph"
    assert graph.quantize.proc_params["delta_encode"] is False, "the host must not Delta-encode on netx"
    assert lava.timing["input_path"] == "netx" == lava.counts["input_path"]
    emulator = nf.fly(nf.SdnnPolicy.load(DEFAULT_NET, input_path="netx"), "undock", [SEED], steps=8)[0]
    np.testing.assert_array_equal(lava.actions, emulator.actions)
    assert np.ptp(lava.actions) > 0.01, "a constant action would make the comparison vacuous"
    netx = nf.fly(policy, "undock", [SEED], backend="lava-cpu", steps=2, sdnn_model="netx")[0]
    assert netx.timing["sdnn_model"] == "netx"
    np.testing.assert_array_equal(netx.actions, emulator.actions[:2])


@pytest.fixture
def opens(monkeypatch):
    """Every ``h5py.File`` this (the parent) process opens from now on, by path."""
    seen = []
    real = h5py.File

    def counting(name, *args, **kwargs):
        seen.append(str(name))
        return real(name, *args, **kwargs)

    monkeypatch.setattr(h5py, "File", counting)
    return seen


def test_a_lava_episode_reads_the_netx_file_once_in_the_parent(opens):
    cfg = dataclasses.replace(eval_env_config("undock"), episode_length=5)
    episode = closed_loop.fly_lava_episodes("lava-cpu", DEFAULT_NET, cfg, [SEED])[0]
    assert len(episode.actions) == 5
    assert opens == [str(DEFAULT_NET)], "read once, by load_actor; the graph and the replay take what it read"


def test_flying_a_policy_reads_nothing_again(opens):
    policy = nf.SdnnPolicy.load(DEFAULT_NET)
    assert opens == [str(DEFAULT_NET)]
    episode = nf.fly(policy, "undock", [SEED], backend="lava-cpu", steps=5)[0]
    assert len(episode.actions) == 5
    assert opens == [str(DEFAULT_NET)], "the policy holds the network and metadata already"
