"""Operation counts of a flown episode: the SDNN's messages and synaptic ops per Lava step, the ANN's MACs.

An SDNN episode's counts come from replaying its recorded observations through the bit-exact emulator at batch
1 (``neuroflyer.netx.emulator``): the same network state, step by step, as the run that flew it, so the counts
are those of that run, Lava's included. The replay's actions are compared with the recorded ones; a mismatch
(``replay_actions_match`` false, e.g. a chip running another SigmaDelta model) says the counts are the
emulator's, not the flight's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def sdnn_activity(
    net_path: str | Path | None,
    observations: np.ndarray,
    actions: np.ndarray,
    steps_per_control: int,
    per_step: bool = True,
) -> dict:
    """Synaptic ops and messages per Lava step of one episode (means, and the series if ``per_step``).

    Args:
        net_path: the netx file flown (None: the shipped one).
        observations: (T, OBS_DIM) the observations each action was computed from.
        actions: (T, ACTION_DIM) the actions flown, to check the replay against.
        steps_per_control: K, the Lava steps per control step of the flight.
        per_step: also return ``synops_per_lava_step_series``: K entries per control step, its own Lava steps
            (``netx.host.ControlClock``; the pre-roll's are left out). Reading the counters every step costs about
            as much as the replay itself.
    """
    from neuroflyer.netx.emulator_controller import EmulatorController

    em = EmulatorController.from_file(_net(net_path), 1, steps_per_control).emulator
    em.reset()
    clock = em.meta.codec.clock
    k = clock.steps_per_control
    synops = np.zeros(len(observations) * k)
    messages = np.zeros_like(synops)
    replayed = np.zeros_like(np.asarray(actions, dtype=np.float64))
    prev_syn = prev_msg = 0.0
    for t, obs in enumerate(np.asarray(observations)):
        # The series holds each control step's own K Lava steps; the first's pre-roll steps come before them.
        first_own = clock.steps_of_control(t == 0) - k
        for j, x_step in enumerate(em.control_inputs(obs[None])):
            y = em.step(x_step)
            if not per_step:
                continue
            counts = em.counts()  # means since reset; totals are mean x inferences
            tot_syn = round(float(counts.synops.sum()) * counts.inferences)
            tot_msg = round(float(counts.messages.sum()) * counts.inferences)
            if j >= first_own:
                i = t * k + j - first_own
                synops[i], messages[i] = tot_syn - prev_syn, tot_msg - prev_msg
            prev_syn, prev_msg = tot_syn, tot_msg
        replayed[t] = em.meta.codec.decode(y)[0]
    counts = em.counts()  # means over every Lava step since the reset
    neurons = int(sum(layer.n_out for layer in em.net.layers))
    return {
        **({"synops_per_lava_step_series": synops} if per_step else {}),
        "synops_per_lava_step": float(counts.synops.sum()),
        "messages_per_lava_step": float(counts.messages.sum()),
        "neuron_updates_per_lava_step": float(neurons),
        "dense_macs_per_inference": float(counts.dense_macs.sum()),
        "synops_per_layer_per_lava_step": dict(zip(counts.names, map(float, counts.synops), strict=True)),
        "replay_actions_match": bool(np.array_equal(replayed, np.asarray(actions, dtype=np.float64))),
        "limit_violations": _limit_violations(em),
        "sigma_delta_model": getattr(em, "sigma_delta", None),
    }


def ann_counts(actor) -> dict:
    """MACs and weights (biases included) of one dense evaluation of a torch MLP."""
    from torch import nn

    linears = [m for m in actor.modules() if isinstance(m, nn.Linear)]
    macs = sum(m.in_features * m.out_features for m in linears)
    weights = sum(p.numel() for m in linears for p in m.parameters())
    return {"dense_macs_per_inference": float(macs), "weights_per_inference": float(weights)}


def _net(net_path):
    from neuroflyer.models.shipped import DEFAULT_NET

    return Path(net_path) if net_path is not None else DEFAULT_NET


def _limit_violations(em):
    """The emulator's count of messages beyond 16 bits and states beyond 24 bits, where it keeps one."""
    report = getattr(em, "limit_violations", None)
    if report is None:
        return None
    try:
        return _jsonable(report() if callable(report) else report)
    except Exception as exc:  # a diagnostic only: its failure must not cost the episode
        return f"unavailable ({type(exc).__name__}: {exc})"


def _jsonable(value):
    """A counter as JSON can carry it."""
    import dataclasses

    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if value is None:
        return None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return np.asarray(value).tolist()
    if isinstance(value, np.integer | np.floating | int | float | bool | str):
        return value.item() if isinstance(value, np.generic) else value
    return repr(value)
