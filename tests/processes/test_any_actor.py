"""Any ReLU MLP converts with the default recipe and nothing else: an 8-32-32-32-4 actor calibrated on its own
observations, flown open loop by the emulator and by Lava (Quantize -> netx network -> Dequantize, built from
the file's host codec), bit for bit."""

import numpy as np
import pytest
import torch
from lava.proc.io import sink, source
from torch import nn

from neuroflyer.lava_runtime import run_graph
from neuroflyer.netx.convert import convert
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import read_metadata
from neuroflyer.netx.network import load_network
from neuroflyer.netx.run_config import sim_config
from neuroflyer.netx.validate import load_astrobee_sdnn
from neuroflyer.processes.policy import SdnnPolicy

SIZES = (8, 32, 32, 32, 4)
CONTROL_STEPS = 15


def relu_mlp(sizes, seed: int = 3) -> nn.Sequential:
    """A ReLU MLP with default init, its hidden layers scaled so their activations are of order 1-10."""
    torch.manual_seed(seed)
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=False)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    with torch.no_grad():
        for m in layers[::2]:
            m.weight.mul_(3.0)
    return nn.Sequential(*layers)


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    actor = relu_mlp(SIZES)
    rng = np.random.default_rng(5)
    episodes = np.cumsum(rng.normal(scale=0.05, size=(4, 120, SIZES[0])), axis=1)  # (episodes, steps, obs)
    path = convert(actor, out=tmp_path_factory.mktemp("any") / "any.net", calibration=episodes)
    return actor, episodes, path


def test_the_shape_comes_from_the_actor_and_no_astrobee_dither(converted):
    _, _, path = converted
    meta = read_metadata(path)
    assert (meta.obs_dim, meta.action_dim) == (8, 4)
    assert [layer.n_out for layer in load_network(path).layers] == [8, 32, 32, 32, 4]
    assert (
        meta.codec.dither == 0 and meta.codec.dither_signs.size == 0
    )  # Astrobee's signs fit 12 entries only
    assert meta.codec.clock.preroll_steps == 8 and meta.codec.input_gain != 24.0  # fitted, not Astrobee's
    assert meta.report["check"]["violations_total"] == 0  # on its held-out check episode
    with pytest.raises(NetxError, match="the environment's observation has 12 entries"):
        load_astrobee_sdnn(path)  # it runs anywhere but in the Astrobee environment


def lava_actions(path, obs: np.ndarray, input_path: str, sdnn_model: str = "one-process") -> np.ndarray:
    """Actions of the policy's Lava processes (Quantize -> Sdnn -> Dequantize) on ``obs`` (one row per control
    step), each read at its control step's last Lava step."""
    policy = SdnnPolicy.load(path, input_path=input_path)
    codec = policy.codec
    per_step = codec.clock.hold(obs)
    steps = len(per_step)
    chain = policy.lava_processes()
    src = source.RingBuffer(data=per_step.T.copy())
    out = sink.RingBuffer(shape=(policy.action_dim,), buffer=steps)
    src.s_out.connect(chain.quantize.inp)
    chain.dequantize.out.connect(out.a_in)
    extra = {source.RingBuffer: source.PySendModelFloat, sink.RingBuffer: sink.PyReceiveModelFloat}
    actions, _ = run_graph(
        src, sim_config(extra=extra, sdnn_model=sdnn_model), steps, lambda: out.data.get().T
    )
    return np.asarray(actions)[codec.clock.readout()]


@pytest.mark.parametrize("input_path", ["host", pytest.param("netx", marks=pytest.mark.slow)])
def test_emulator_and_lava_fly_it_bit_for_bit(converted, input_path):
    actor, episodes, path = converted
    obs = episodes[1, :CONTROL_STEPS]
    policy = SdnnPolicy.load(path, input_path=input_path)
    emulated = np.stack([policy.act(o) for o in obs])
    if input_path == "netx":  # the emulator's own act: the file's Input block in the network
        emu = Emulator.from_file(path)
        np.testing.assert_array_equal(emulated, np.concatenate([emu.act(o[None]) for o in obs]))
    for sdnn_model in ("one-process", "netx"):  # the SDNN process's CPU model and netx's blocks
        lava = lava_actions(path, obs, input_path, sdnn_model)
        assert lava.shape == (CONTROL_STEPS, 4)
        np.testing.assert_array_equal(lava, emulated, err_msg=sdnn_model)
    with torch.no_grad():
        ann = np.clip(actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy(), -1, 1)
    assert np.ptp(emulated, axis=0).min() > 0.01, "the actions should follow the observations"
    # Thresholds and the Dense delays make it lag the float actor a little, never lose it.
    assert np.abs(emulated - ann).mean() < 0.3 * np.abs(ann).mean(), "the SDNN should be the actor"
