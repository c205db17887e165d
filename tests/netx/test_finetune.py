"""Fine-tuning on the chip's arithmetic: the torch model is the emulator bit for bit, fine-tuning lowers the
closed-loop error of a coarse SDNN of the shipped policy, and its file runs in netx exactly as emulated."""

import dataclasses

import numpy as np
import pytest
import torch

from neuroflyer.envs import OBS_DIM
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.dither import DITHER_SIGNS
from neuroflyer.netx.finetune.chip_model import ChipParams, ChipSdnn, quantized_inputs
from neuroflyer.netx.finetune.netx_file import chip_controller, read_params, write_params
from neuroflyer.netx.finetune.rollouts import fly_sdnn, observation_batch
from neuroflyer.netx.finetune.train import FinetuneConfig, finetune, validation_score
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.metadata import SdnnMetadata

GAIN = fp.INPUT_INT_LIMIT / (fp.WEIGHT_SCALE * 2.0)
"""The input gain that saturates |obs| at 2 (the export's default)."""
OFFSET = 0.03
"""Added to the host's output bias: a steady force at the goal that fine-tuning has to find and remove."""
OBS_LIMIT = 1.0
"""The host saturates |obs| here, half the input neuron's own point at ``GAIN``."""
DITHER = 0.002
"""The host's dither, so the chip model is checked against the emulator with it."""


@pytest.fixture(scope="module")
def actor():
    from neuroflyer.models.actor import load_policy
    from neuroflyer.models.shipped import DEFAULT_POLICY

    return load_policy(DEFAULT_POLICY).actor


@pytest.fixture(scope="module")
def coarse(actor):
    """The shipped actor at threshold 0.1, per-neuron scales on 20 calibration episodes, an output bias off
    by ``OFFSET``, and the host's saturation at ``OBS_LIMIT`` (below the input neuron's own point)."""
    from neuroflyer.apps.calibration import record_observations
    from neuroflyer.netx.actor_layout import actor_parameters
    from neuroflyer.netx.neuron_scales import neuron_scales
    from neuroflyer.netx.rescale import apply_scales

    obs = np.clip(record_observations(actor, range(6000, 6020)), -OBS_LIMIT, OBS_LIMIT)
    w, b = actor_parameters(actor)
    scales = neuron_scales(w, b, obs, GAIN, episode_length=200, startup_steps=16)
    sw, sb = apply_scales(w, b, scales)
    q = [fp.quantize_8bit(a) for a in (*sw, *sb)]
    return ChipParams(
        weights=q[:3],
        biases=q[3:],
        vth_mant=[6, 6],
        input_vth_mant=0,
        codec=HostCodec(
            input_gain=GAIN,
            output_scale=scales.output,
            output_bias=b[-1] + OFFSET,
            steps_per_control=4,
            ramp_steps=16,
            obs_limit=OBS_LIMIT,
            dither=DITHER,
            dither_signs=DITHER_SIGNS,
        ),
    )


def _meta(p: ChipParams) -> SdnnMetadata:
    return SdnnMetadata(
        obs_dim=OBS_DIM,
        action_dim=6,
        layer_scales=(1.0, 1.0),
        threshold=p.vth_mant[0] / 64,
        input_threshold=0.0,
        codec=p.codec,
        sigma_delta_model="chip",
    )


@pytest.mark.parametrize("preroll", [False, True], ids=["ramp-in-episode", "pre-rolled"])
def test_torch_chip_model_flies_exactly_as_the_emulator(coarse, preroll):
    coarse = dataclasses.replace(coarse, codec=coarse.codec.replace(preroll=preroll))
    episodes, ctl = fly_sdnn(coarse, "random", [300001, 300002, 300003])
    obs = observation_batch(episodes)
    model = ChipSdnn(coarse)
    out = model(torch.from_numpy(quantized_inputs(obs, coarse)))
    flown = np.stack([e.actions for e in episodes])
    np.testing.assert_array_equal(out["actions"].detach().numpy(), flown)
    out["actions"].sum().backward()  # the straight-through graph reaches every trained parameter
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in [*model.weights, *model.biases])


def test_written_file_flies_as_the_chip_controller(coarse, tmp_path):
    from neuroflyer.netx.emulator import Emulator

    path = tmp_path / "coarse.net"
    write_params(coarse, _meta(coarse), path)
    params, meta = read_params(path)
    assert params.vth_mant == [6, 6] and meta.codec.ramp_steps == 16 and params.codec.dither == DITHER
    emu = Emulator.from_file(path, batch=2, sigma_delta="chip")
    ctl = chip_controller(coarse, 2)
    ctl.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):  # the ramp (16 Lava steps) and beyond
        o = rng.normal(0, 0.5, (2, OBS_DIM))
        np.testing.assert_array_equal(emu.act(o), ctl(o))


@pytest.fixture(scope="module")
def tuned(actor, coarse):
    cfg = FinetuneConfig(
        rounds=1, episodes=3, epochs=4, batch=1, validation=6, lr=5e-4, seed0=20000, action_delays=()
    )
    return finetune(actor, coarse, cfg, progress=lambda s: None)


def test_finetuning_lowers_the_closed_loop_error(coarse, tuned):
    seeds = range(20000 + 3, 20000 + 9)  # the validation goals finetune chose by
    before, _ = validation_score(fly_sdnn(coarse, "random", seeds)[0])
    after, _ = validation_score(fly_sdnn(tuned.params, "random", seeds)[0])
    assert after < 0.9 * before
    assert tuned.params.vth_mant == [6, 6]  # thresholds kept unless they are asked to learn
    assert [h["round"] for h in tuned.history] == [0, 1]


def test_finetuned_file_runs_in_netx_exactly_as_emulated(tuned, tmp_path):
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.lava_run import run_in_lava

    path = tmp_path / "tuned.net"
    write_params(tuned.params, _meta(tuned.params), path)
    obs = np.repeat(np.random.default_rng(1).normal(0, 0.3, (10, OBS_DIM)), 4, axis=0)
    x, _ = tuned.params.codec.replace(obs_limit=0.0).quantize(obs)
    emulated = Emulator.from_file(path, sigma_delta="chip").run(x)
    lava = run_in_lava(path, x, sigma_delta="chip").outputs
    assert np.abs(emulated).max() > 0
    np.testing.assert_array_equal(emulated, lava)


def test_thresholds_learn_on_the_chip_grid(actor, coarse):
    cfg = FinetuneConfig(
        rounds=1, episodes=2, epochs=1, validation=2, threshold_lr=0.05, seed0=20100, action_delays=()
    )
    res = finetune(actor, coarse, cfg, progress=lambda s: None)
    last = res.history[-1]["thresholds"]
    assert all(isinstance(m, int) for m in last) and last != [6, 6]


def test_the_ann_labels_the_dithered_observation_the_sdnn_is_fed(actor, coarse, monkeypatch):
    import neuroflyer.netx.finetune.train as train

    fed, labelled = [], []
    quantize, label = train.quantized_inputs, train.ann_labels
    monkeypatch.setattr(train, "quantized_inputs", lambda obs, p: fed.append(obs) or quantize(obs, p))
    monkeypatch.setattr(train, "ann_labels", lambda a, obs: labelled.append(obs) or label(a, obs))
    cfg = FinetuneConfig(rounds=1, episodes=1, epochs=1, batch=1, validation=1, action_delays=())
    finetune(actor, coarse, cfg, progress=lambda s: None)
    offsets = labelled[0] - fed[0]
    assert np.abs(offsets).max() == pytest.approx(DITHER)
    flips = np.where(np.arange(fed[0].shape[1]) % 2, -1.0, 1.0)[:, None]
    np.testing.assert_allclose(offsets, np.broadcast_to(DITHER * flips * DITHER_SIGNS, fed[0].shape))


def test_each_round_also_flies_its_goals_at_the_action_delays(actor, coarse, monkeypatch):
    import neuroflyer.netx.finetune.train as train

    flown, fed = [], []
    fly_ann, fly_sdnn_, quantize = train.fly_ann, train.fly_sdnn, train.quantized_inputs

    def ann(a, task, seeds, action_delay=0):
        flown.append(("ann", task, action_delay))
        return fly_ann(a, task, seeds, action_delay)

    def sdnn(p, task, seeds, sigma_delta, action_delay=0, **kw):
        flown.append(("sdnn", task, action_delay))
        return fly_sdnn_(p, task, seeds, sigma_delta, action_delay=action_delay, **kw)

    monkeypatch.setattr(train, "fly_ann", ann)
    monkeypatch.setattr(train, "fly_sdnn", sdnn)
    monkeypatch.setattr(train, "quantized_inputs", lambda obs, p: fed.append(obs) or quantize(obs, p))
    cfg = FinetuneConfig(rounds=1, episodes=2, epochs=1, batch=1, validation=1, action_delays=(3,))
    finetune(actor, coarse, cfg, progress=lambda s: None)
    data = [f for f in flown if f[1] == "undock" or f[2]]  # validation flies the random goals undelayed
    assert data == [("ann", "undock", 0), ("ann", "random", 3), ("sdnn", "undock", 0), ("sdnn", "random", 3)]
    # the expert's and the round's flights, 2 random goals undelayed and 2 delayed plus the undock each
    assert fed[0].shape[0] == 2 * (2 + 1 + 2)
    late = fly_ann(actor, "random", [20000], 3)[0].observations
    assert not np.allclose(late, fly_ann(actor, "random", [20000])[0].observations)
