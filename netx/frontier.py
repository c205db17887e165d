"""One point of the precision/operations frontier: a netx file flown closed loop by the bit-exact emulator.

A point carries the pose metrics (medians over random goals, and the undock), the success rate, the
trajectory RMSE relative to the ANN's on the same goals, the synaptic operations per Lava step over the
dense network's multiply-accumulates (``synops_fraction``, with the dense count taken from the network:
12*64 + 64*64 + 64*6 = 5,248 here), the Loihi 2 limit violations, and an op-count energy estimate.

The energy is an estimate, the dynamic op-count term only: synaptic operations x the all-in dynamic energy
per SynOp of ``neuroflyer.netx.energy_model`` (``allin_dynamic_energy_nj``). It is not a measurement: static
power and host I/O dominate a closed loop's energy and are not in it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from neuroflyer.envs import eval_env_config, fly
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.energy_model import allin_dynamic_energy_nj


def pose_metrics(episodes, reference=None) -> dict:
    """Medians and success of the episodes; with ``reference`` (the ANN's episodes on the same seeds), the
    ratio of their mean trajectory RMSEs (position and orientation)."""
    pos = np.array([e.final_position_m for e in episodes]) * 100
    ang = np.array([e.final_orientation_deg for e in episodes])
    out = {
        "episodes": len(episodes),
        "median_final_cm": float(np.median(pos)),
        "median_final_deg": float(np.median(ang)),
        "p90_final_cm": float(np.percentile(pos, 90)),
        "p90_final_deg": float(np.percentile(ang, 90)),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "rmse_cm": float(np.mean([e.rmse_position_m for e in episodes]) * 100),
        "rmse_deg": float(np.mean([e.rmse_orientation_deg for e in episodes])),
    }
    if reference is not None:
        ref = pose_metrics(reference)
        out["rmse_ratio_position"] = out["rmse_cm"] / ref["rmse_cm"]
        out["rmse_ratio_orientation"] = out["rmse_deg"] / ref["rmse_deg"]
    return out


def ann_episodes(actor, seeds: Sequence[int]) -> dict:
    """The float actor's episodes on the random goals ``seeds`` and on the undock (the RMSE reference)."""
    from neuroflyer.models.actor import ActorController

    return {
        "random": fly(ActorController(actor), eval_env_config("random"), list(seeds)),
        "undock": fly(ActorController(actor), eval_env_config("undock"), [0]),
    }


def evaluate_file(
    path: str | Path, seeds: Sequence[int], sigma_delta: str, reference: dict | None = None
) -> dict:
    """Fly the file on the random goals ``seeds`` and the undock; the point's figures (JSON-ready)."""
    point: dict = {"sigma_delta_model": sigma_delta}
    synops, violations = {}, 0
    for task, task_seeds in (("random", list(seeds)), ("undock", [0])):
        ctl = EmulatorController.from_file(path, len(task_seeds), sigma_delta=sigma_delta)
        episodes = fly(ctl, eval_env_config(task), task_seeds)
        point[task] = pose_metrics(episodes, None if reference is None else reference[task])
        counts = ctl.emulator.counts()
        synops[task] = counts
        violations += int(ctl.emulator.limit_violations().total().sum())
    counts = synops["random"]
    point["synops_per_lava_step"] = float(counts.synops.sum())
    point["dense_macs"] = int(counts.dense_macs.sum())
    point["synops_fraction"] = counts.synops_fraction
    point["undock_synops_fraction"] = synops["undock"].synops_fraction
    point["limit_violations"] = violations
    k = ctl.emulator.meta.codec.steps_per_control
    point["energy_nj_per_lava_step"] = allin_dynamic_energy_nj(point["synops_per_lava_step"])
    point["energy_nj_per_action"] = point["energy_nj_per_lava_step"] * k
    return point
