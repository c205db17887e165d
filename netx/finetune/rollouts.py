"""Closed-loop data for fine-tuning: episodes flown by the SDNN itself (the emulator flies), labelled by the ANN.

This is DAgger: the network learns on the states its own flight visits, near the goal included, where the
ANN's actions say what it should have done.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.netx.finetune.chip_model import ChipParams
from neuroflyer.netx.finetune.netx_file import chip_controller
from neuroflyer.netx.sigma_delta import CHIP


def fly_sdnn(
    params: ChipParams,
    task: str,
    seeds: Sequence[int],
    sigma_delta: str = CHIP,
    track_peaks=False,
    action_delay: int = 0,
):
    """Episodes of ``params`` flown by the emulator, and the controller (its counts and peaks)."""
    ctl = chip_controller(params, len(seeds), sigma_delta, track_peaks)
    return fly(ctl, eval_env_config(task, action_delay=action_delay), seeds), ctl


def fly_ann(actor, task: str, seeds: Sequence[int], action_delay: int = 0):
    """Episodes flown by the float actor (``action_delay`` control steps between its command and the fans)."""
    from neuroflyer.models.actor import ActorController

    return fly(ActorController(actor), eval_env_config(task, action_delay=action_delay), seeds)


def observation_batch(episodes) -> np.ndarray:
    """(B, C, 12) observations of equally long episodes."""
    return np.stack([e.observations for e in episodes])


def ann_labels(actor, obs: np.ndarray) -> np.ndarray:
    """The ANN's clipped actions on (..., 12) observations (what the SDNN is trained to reproduce)."""
    with torch.no_grad():
        a = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
    return np.clip(a, -1.0, 1.0)
