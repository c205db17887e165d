"""Closed-loop data for fine-tuning: episodes flown by the SDNN itself (the emulator flies), labelled by the ANN.

This is DAgger: the network learns on the states its own flight visits, near the goal included, where the
ANN's actions say what it should have done.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.finetune.chip_model import ChipParams
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import SIGMA_DELTA, NetxNetwork, sdnn_from_arrays
from neuroflyer.netx.sigma_delta import CHIP


def network_of(params: ChipParams) -> NetxNetwork:
    """The network netx builds from a file holding ``params`` (without writing one)."""
    ints = [np.rint(np.asarray(a) * fp.WEIGHT_SCALE).astype(int) for a in (*params.weights, *params.biases)]
    n = len(params.weights)
    net = sdnn_from_arrays(ints[:n], ints[n:], params.vth_mant[0], params.input_vth_mant)
    hidden = [layer for layer in net.layers if layer.neuron == SIGMA_DELTA]
    for layer, mant in zip(hidden, params.vth_mant, strict=True):
        layer.vth, layer.vth_mant = int(mant) << (fp.SPIKE_EXP + fp.STATE_EXP), int(mant)
    return net


def metadata_of(params: ChipParams) -> SdnnMetadata:
    """The network sizes and thresholds of ``params`` with its host codec (what ``Emulator.act`` needs)."""
    return SdnnMetadata(
        obs_dim=params.weights[0].shape[1],
        action_dim=params.weights[-1].shape[0],
        layer_scales=tuple(1.0 for _ in params.biases),  # informational only; the file's own are kept
        threshold=params.vth_mant[0] / fp.WEIGHT_SCALE,
        input_threshold=params.input_vth_mant / fp.WEIGHT_SCALE,
        codec=params.codec,
        hidden_thresholds=tuple(m / fp.WEIGHT_SCALE for m in params.vth_mant),
    )


def chip_controller(params: ChipParams, batch: int, sigma_delta: str = CHIP, track_peaks: bool = False):
    """``params`` flown by the bit-exact emulator through ``Emulator.act`` (ramp, saturation, K), as a file
    holding them flies: an ``EmulatorController`` for ``batch`` robots (``track_peaks``: record the largest
    states and messages)."""
    emulator = Emulator(network_of(params), batch, sigma_delta, metadata_of(params), track_peaks=track_peaks)
    return EmulatorController(emulator)


def fly_sdnn(params: ChipParams, task: str, seeds: Sequence[int], sigma_delta: str = CHIP, track_peaks=False):
    """Episodes of ``params`` flown by the emulator, and the controller (its counts and peaks)."""
    ctl = chip_controller(params, len(seeds), sigma_delta, track_peaks)
    return fly(ctl, eval_env_config(task), seeds), ctl


def fly_ann(actor, task: str, seeds: Sequence[int]):
    """Episodes flown by the float actor."""
    from neuroflyer.models.actor import ActorController

    return fly(ActorController(actor), eval_env_config(task), seeds)


def observation_batch(episodes) -> np.ndarray:
    """(B, C, 12) observations of equally long episodes."""
    return np.stack([e.observations for e in episodes])


def ann_labels(actor, obs: np.ndarray) -> np.ndarray:
    """The ANN's clipped actions on (..., 12) observations (what the SDNN is trained to reproduce)."""
    with torch.no_grad():
        a = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
    return np.clip(a, -1.0, 1.0)
