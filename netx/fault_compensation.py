"""Dead-neuron compensation: a hidden neuron known to be dead (or stuck) is replaced by its mean activation.

A neuron j of a hidden layer that never sends leaves every neuron i of the next layer short of its share
w_ij * a_j. With its mean activation over nominal flights, mean(a_j), the host adds that share back as a
constant (state units, the Dense's shift included)::

    next layer SigmaDelta:   bias_i += w_ij * mean(a_j) / 2**6 * 2**weight_exp      (rounded; the chip's bias)
    next layer the output:   y_i    += the same                                     (the host, before decoding)

and for a neuron stuck at v the difference, w_ij * (mean(a_j) - v). The means come from ``CALIBRATION_SEEDS``'
nominal random-goal flights of the same file (training-side goals, never the held-out ones), sampled after each
control step. The host is assumed to know which neurons are dead and what a stuck one holds (a self-test: the
activity counters of a neuron that never sends, its act Var read back); the controller takes them from the
fault schedule.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.netx import faults as F
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.network import SIGMA_DELTA

CALIBRATION_SEEDS = tuple(range(16))
"""Goal seeds of the flights the mean activations come from."""
_MEANS: dict = {}


def mean_activations(net_path) -> np.ndarray:
    """Each spiking neuron's mean act (state units) over the calibration flights, cached per file."""
    key = (str(Path(net_path).resolve()), Path(net_path).stat().st_mtime_ns)
    if key not in _MEANS:
        from neuroflyer.envs import fly
        from neuroflyer.envs.episode import eval_env_config
        from neuroflyer.netx.fault_controller import FaultController

        seeds = list(CALIBRATION_SEEDS)
        probe = FaultController(net_path, seeds, [])
        total = np.zeros(probe.robots[0]._act.shape[0])
        count = 0

        def sample(obs):
            nonlocal total, count
            out = step(obs)
            total += sum(emu._act[:, 0].astype(np.float64) for emu in probe.robots)
            count += len(probe.robots)
            return out

        step = probe.__call__
        probe.reset()
        fly(lambda obs: sample(obs), eval_env_config("random"), seeds)
        _MEANS[key] = total / max(count, 1)
    return _MEANS[key]


def compensation(emu, schedule: F.Schedule, means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(bias additions of the SigmaDelta rows (n_sd,), output offsets (n_out,)) for the schedule's dead and
    stuck neurons, in state units."""
    layers = emu.net.layers
    bias = np.zeros(emu.n_sd)
    y = np.zeros(emu.n_out)
    ev = schedule.events[(schedule.events["kind"] == F.DEAD) | (schedule.events["kind"] == F.STUCK)]
    for e in ev:
        layer, j = int(e["layer"]), int(e["index"])
        row = emu._spk_row[layer] + j
        lost = means[row]
        if int(e["kind"]) == F.STUCK:
            lost -= float(e["value"]) * (1 << fp.OUTPUT_EXP)
        nxt = layers[layer + 1]
        share = nxt.weight[:, j].astype(np.float64) * lost / (1 << fp.STATE_EXP) * 2.0**nxt.weight_exp
        if nxt.neuron == SIGMA_DELTA:
            start = emu._den_row[layer + 1]
            bias[start : start + nxt.n_out] += share
        else:
            y += share
    return np.rint(bias), np.rint(y)
