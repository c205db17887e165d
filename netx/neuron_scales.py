"""Per-neuron rescaling: each hidden neuron gets its own scale, as large as its own limits allow.

ReLU is positively homogeneous per neuron, so neuron j of hidden layer l can carry s_j * h_j (its weight row
and bias times s_j, the next layer's weight column divided by s_j) without changing the function. A layer's
Delta threshold is one number in the file (vThMant), so a neuron with a large scale sees that threshold as a
finer one in the actor's units: 0.094 / s_j. With one scale per layer every neuron is held to the layer's
most constrained neuron; per neuron, each is held to its own:

- its state: |sigma_j| and act_j within ``state_target`` (24-bit limit 32) on the calibration observations;
- its bias and its incoming weights within the 8-bit range (+-3.97 after the previous scales);
- its per-step change within ``message_target`` (16-bit limit 8): each step of the start-up ramp from the zero
  state (the first carries the whole bias), and the changes between consecutive control steps of one
  episode (never those across the episode boundaries of the recording).

The output layer is scaled per action (its state bound and weight bound), as in ``rescale``; all of it is
undone on the host by ``output_scale``. Nothing here is unknown to the chip: the file is an ordinary netx file.
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.rescale import Scales, float_layers


def _bound(value: np.ndarray, limit: float) -> np.ndarray:
    value = np.asarray(value, dtype=np.float64)
    return np.where(value > 0, limit / np.maximum(value, 1e-300), np.inf)


def neuron_scales(
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    obs: np.ndarray,
    input_gain: float,
    state_target: float = 24.0,
    message_target: float = 7.5,
    weight_limit: float = fp.WEIGHT_LIMIT - 1 / fp.WEIGHT_SCALE,
    episode_length: int | None = None,
    startup_steps: int = 1,
    margin: float = 0.8,
) -> Scales:
    """Per-neuron scales within the limits on ``obs`` (n, n_in), already saturated as the quantizer will.

    Returns ``rescale.Scales`` whose ``hidden`` holds one array per layer (``rescale.apply_scales`` takes it).

    Args:
        message_target: bound on per-step activation changes (inf: none, for the simulation only).
        episode_length: control steps per recorded episode, so changes across episodes are not counted.
        startup_steps: Lava steps the first observation is spread over (the start-up ramp's length, or 1).
        margin: fraction of ``state_target`` each neuron's state may reach. With one scale per layer only the
            layer's most constrained neuron reaches the target; here every neuron does, so unseen flights
            push more of them past it (0.8 kept 200 unseen goals of the shipped policy inside 24 bits).
    """
    pre = float_layers(weights, biases, obs)
    startup = _startup_changes(weights, biases, obs, episode_length, startup_steps)
    prev = np.broadcast_to(np.asarray(input_gain, dtype=np.float64), (weights[0].shape[1],)).copy()
    hidden = []
    for li, (w, b, z) in enumerate(zip(weights[:-1], biases, pre[:-1], strict=False)):
        h = np.maximum(z, 0.0)
        state = np.maximum(np.abs(z - b).max(axis=0), h.max(axis=0))
        bounds = [
            _bound(state, state_target * margin),
            _bound(np.abs(b), weight_limit),
            _bound((np.abs(w) / prev[None, :]).max(axis=1), weight_limit),
        ]
        if np.isfinite(message_target):
            first = h.max(axis=0) / max(startup_steps, 1) if startup is None else startup[li]
            change = np.maximum(_step_change(h, episode_length), first)
            bounds.append(_bound(change, message_target))
        s = np.minimum.reduce(bounds)
        s[~np.isfinite(s)] = 1.0  # a neuron that never fires and has no weights: any scale works
        hidden.append(s)
        prev = s
    out = np.minimum(
        _bound(np.abs(pre[-1]).max(axis=0), state_target * margin),
        _bound((np.abs(weights[-1]) / prev[None, :]).max(axis=1), weight_limit),
    )
    out[~np.isfinite(out)] = 1.0
    gain = float(input_gain) if np.ndim(input_gain) == 0 else np.asarray(input_gain, dtype=np.float64)
    return Scales(gain, tuple(hidden), out)


def _startup_changes(weights, biases, obs, episode_length, startup_steps) -> list[np.ndarray] | None:
    """Per hidden layer, the largest change of one start-up step: the ramp's k-th step carries
    h(k x0 / R) - h((k - 1) x0 / R) from the zero state, with x0 an episode's first observation.

    A hidden neuron receives its whole bias at the first step, so a bound of h.max / R alone can be too loose.
    None where the episodes are not known (the bound falls back to h.max / R)."""
    if episode_length is None or len(obs) % episode_length:
        return None
    r = max(int(startup_steps), 1)
    x0 = obs[::episode_length]
    ramped = (x0[None] * (np.arange(1, r + 1) / r)[:, None, None]).reshape(-1, obs.shape[1])
    out = []
    for z in float_layers(weights, biases, ramped)[:-1]:
        h = np.maximum(z, 0.0).reshape(r, len(x0), -1)
        out.append(np.abs(np.diff(h, axis=0, prepend=0.0)).max(axis=(0, 1)))
    return out


def _step_change(h: np.ndarray, episode_length: int | None) -> np.ndarray:
    if episode_length is None or len(h) % episode_length:
        return np.abs(np.diff(h, axis=0)).max(axis=0)
    per_episode = h.reshape(-1, episode_length, h.shape[1])
    return np.abs(np.diff(per_episode, axis=1)).max(axis=(0, 1))
