"""The stages that fit a conversion to its actor: the calibration's fit/check split, the host's saturation and
gain from the fit episodes, the check episodes' open-loop measurement, and the thresholds of an error budget.

With ``obs_limit = input_gain = AUTO`` (``netx.recipe``), on the fit episodes' observations x (after the
saturation) and their per-control-step changes dx within an episode (h = ``obs_headroom``)::

    L = h * max |x|                                     # the host's saturation
    c = min(2047 / (64 L), message_target / (h * max |dx|))   # 12-bit input at L, a 16-bit input message
    c_j = min(2047 / (64 L), message_target / (h max |dx_j|))   # entry j's own message bound (entry_scales)
    s_j = clip(c_j / c, 1, entry_gains)                 # the host feeds c * s_j * x_j

A check run flies the exported network open loop on each check episode from reset (the whole episode one
robot), and compares its actions with the ANN's (after the head and the clip): the p99 / median / max |error|,
the values beyond 16-bit messages and 24-bit states per layer, the largest message or state as a
fraction of its limit (``peak_fraction``, the input's state aside), the fraction of observation entries the host
saturated, and the synaptic operations per Lava step and per action.

The balance: each scale as large as its own limits allow leaves a wide layer's successor with small weights
(its state sums hundreds of inputs, so its scale stays small while the layer before is large), which 8-bit
weights round coarsely. Shrinking hidden layer l's scales by a_l (<= 1) multiplies layer l's weights by a_l and
layer l+1's by 1 / a_l, and no state or message grows; per layer, in two coordinate passes, the factor of
``BALANCE_FACTORS`` whose 8-bit-rounded float network has the smallest mean |action error| on the fit
observations is kept (one whose weights would leave the 8-bit range is not tried).

The error-budget thresholds judge the dead band by the error it adds: the p99 of |SDNN at vThMants m - the
same network at vThMant 0| on the check episodes, open loop (``added_error``), not the error against the ANN,
which the 8-bit weights already set and to which a threshold's own error barely adds at the 99th percentile.
The largest uniform vThMant on ``THRESHOLD_LADDER`` whose added error is within ``action_error`` and no limit
violated (every rung is tried), then each hidden layer raised rung by rung while that holds (fewer messages from
a layer are fewer synaptic operations in the next). Rung 0 adds nothing: it is chosen where every other rung
misses, and where every rung breaks a limit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import DELTA, SIGMA_DELTA, Layer, NetxNetwork
from neuroflyer.netx.recipe import AUTO, ConversionRecipe
from neuroflyer.netx.rescale import Scales, apply_scales, float_layers

BALANCE_FACTORS = (1.0, 0.7, 0.5, 0.35, 0.25, 0.18, 0.125, 0.09, 0.0625)
"""The factors the balance tries on each hidden layer's scales."""
THRESHOLD_LADDER = (0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64)
"""The hidden vThMant values (in 1/64) the error-budget search tries."""


@dataclass
class Calibration:
    """The calibration observations, split into fit and check episodes."""

    fit: np.ndarray
    """(n, n_in) fit observations, episodes one after the other."""
    fit_length: int | None
    """Control steps per fit episode (None: one sequence)."""
    check: np.ndarray | None
    """(episodes, steps, n_in) check episodes; None: none held out."""

    @property
    def fit_episodes(self) -> np.ndarray:
        """(episodes, steps, n_in) the fit observations as episodes (one, where they are one sequence)."""
        if self.fit_length is None:
            return self.fit[None]
        return self.fit.reshape(-1, self.fit_length, self.fit.shape[1])

    @property
    def judged(self) -> np.ndarray:
        """The episodes limits and error budget are judged on: the check episodes, else the fit ones."""
        return self.fit_episodes if self.check is None else self.check


def split_calibration(calibration, n_in: int, check_fraction: float) -> Calibration:
    """(n, n_in) observations (one sequence) or (episodes, steps, n_in) -> fit and check episodes.

    Several episodes: the last ``check_fraction`` of them (at least one) are checked. One sequence or one
    episode: its last ``check_fraction`` of steps. ``NetxError`` for anything but a finite real array of those
    shapes with at least 2 steps per episode."""
    arr = np.asarray(calibration)
    shape = f"(n >= 2, {n_in}) or (episodes, steps >= 2, {n_in})"
    if arr.dtype == bool or arr.dtype.kind not in "iuf":
        raise NetxError(f"calibration observations must be real numbers {shape}; got dtype {arr.dtype}")
    obs = arr.astype(np.float64)
    ok = obs.ndim in (2, 3) and obs.shape[-1] == n_in and obs.shape[-2] >= 2 and obs.size
    if not ok or not np.isfinite(obs).all():
        raise NetxError(
            f"calibration observations must be a finite {shape} array; got {np.shape(calibration)}"
            + ("" if not ok else " with non-finite entries")
        )
    episodes = obs if obs.ndim == 3 else None
    if not check_fraction:
        return Calibration(obs.reshape(-1, n_in), None if episodes is None else obs.shape[1], None)
    if episodes is not None and len(episodes) >= 2:
        n_check = min(max(1, round(len(episodes) * check_fraction)), len(episodes) - 1)
        fit = episodes[:-n_check]
        return Calibration(fit.reshape(-1, n_in), fit.shape[1], episodes[-n_check:])
    seq = obs.reshape(-1, n_in)
    n_check = max(2, round(len(seq) * check_fraction))
    if len(seq) - n_check < 2:
        raise NetxError(
            f"calibration of {len(seq)} observations leaves none to fit beside {n_check} to check"
        )
    return Calibration(seq[:-n_check], None, seq[-n_check:][None])


def entry_scales(
    recipe: ConversionRecipe, obs: np.ndarray, episode_length, gain: float, top: float, shrink=1.0
) -> np.ndarray:
    """The per-entry factors s_j on the common gain ``gain`` (module docstring) on the saturated fit
    observations ``obs``, every entry's 12-bit point kept at the common limit ``top``; an entry that never
    changes keeps 1."""
    change = recipe.obs_headroom * step_changes(obs, episode_length).max(axis=0, initial=0.0)
    own = np.full(obs.shape[1], fp.INPUT_INT_LIMIT / (fp.WEIGHT_SCALE * max(top, 1e-12)))
    if np.isfinite(recipe.message_target):
        with np.errstate(divide="ignore"):
            own = np.minimum(own, np.where(change > 0, recipe.message_target * shrink / change, np.inf))
    own = np.where(change > 0, own, gain)
    return np.clip(own / gain, 1.0, min(float(recipe.entry_gains), fp.INPUT_INT_LIMIT / gain))


def step_changes(obs: np.ndarray, episode_length: int | None) -> np.ndarray:
    """|x_t - x_{t-1}| within each episode of ``obs`` (n, n_in), never across two episodes."""
    if episode_length is None or len(obs) % episode_length:
        return np.abs(np.diff(obs, axis=0))
    return np.abs(np.diff(obs.reshape(-1, episode_length, obs.shape[1]), axis=1)).reshape(-1, obs.shape[1])


def saturate(
    recipe: ConversionRecipe, cal: Calibration, shrink: float = 1.0
) -> tuple[float | None, np.ndarray, float]:
    """The saturate stage: the input gain (None: the scale stage calibrates it; with ``entry_gains`` > 1 and an
    ``AUTO`` gain, one per entry, c * s_j), the fit observations as the host will feed them, and the host's
    saturation point (0: none). ``shrink`` scales a fitted gain's message
    bound (a refit)."""
    obs, input_gain, host_limit = cal.fit, recipe.input_gain, 0.0
    limit = recipe.obs_limit
    if limit == AUTO:
        limit = recipe.obs_headroom * max(float(np.abs(obs).max()), 1.0 / fp.WEIGHT_SCALE)
    if input_gain == AUTO:
        top = limit if limit is not None else recipe.obs_headroom * float(np.abs(obs).max())
        gain = fp.INPUT_INT_LIMIT / (fp.WEIGHT_SCALE * max(top, 1e-12))
        fed = obs if limit is None else np.clip(obs, -limit, limit)
        change = recipe.obs_headroom * float(step_changes(fed, cal.fit_length).max(initial=0.0))
        if np.isfinite(recipe.message_target) and change > 0:
            gain = min(gain, recipe.message_target * shrink / change)
        input_gain = gain
        # The gain of the widest, fastest entry, common to all, times each entry's own factor.
        if recipe.entry_gains > 1 and recipe.rescale and recipe.neuron_scales:
            input_gain = gain * entry_scales(recipe, fed, cal.fit_length, gain, top, shrink)
    if limit is not None:
        if input_gain is None:  # the largest gain whose own saturation point is the limit
            input_gain = fp.INPUT_INT_LIMIT / (fp.WEIGHT_SCALE * limit)
        host_limit = min(limit, fp.saturation_point(float(np.min(input_gain))))
        obs = np.clip(obs, -host_limit, host_limit)  # what the quantizer feeds
    return input_gain, obs, host_limit


def with_hidden_thresholds(net: NetxNetwork, mants) -> NetxNetwork:
    """A copy of ``net`` whose hidden (SigmaDelta) layers have the vThMant ``mants``, in order."""
    mants, layers = list(mants), []
    for layer in net.layers:
        new = Layer(**vars(layer))
        if layer.neuron == SIGMA_DELTA:
            m = int(mants.pop(0))
            new.vth, new.vth_mant = m << fp.STATE_SHIFT, m
        layers.append(new)
    return NetxNetwork(layers=layers, path=net.path)


def flown_actions(net: NetxNetwork, meta: SdnnMetadata, episodes: np.ndarray, sigma_delta: str):
    """``net``'s finished actions (E, T, n_out) on ``episodes`` (E, T, n_in), open loop, and its emulator."""
    emu = Emulator(net, batch=len(episodes), sigma_delta=sigma_delta, meta=meta, track_peaks=True)
    return np.stack([emu.act(episodes[:, t]) for t in range(episodes.shape[1])], axis=1), emu


def _error(err: np.ndarray) -> dict:
    return {
        "p99": float(np.percentile(err, 99)),
        "median": float(np.median(err)),
        "mean": float(err.mean()),
        "max": float(err.max()),
    }


def check_run(
    net: NetxNetwork,
    meta: SdnnMetadata,
    episodes: np.ndarray,
    reference: np.ndarray,
    sigma_delta: str,
    finest: np.ndarray | None = None,
) -> dict:
    """The check run (module docstring) of ``net`` on ``episodes`` (E, T, n_in) against the ANN's finished
    actions ``reference`` (E, T, n_out), and against ``finest`` (the same network's actions with no dead band,
    ``added_error``) where given; a JSON-ready dict."""
    actions, emu = flown_actions(net, meta, episodes, sigma_delta)
    err = np.abs(actions - reference)
    limits, counts = emu.limit_violations(), emu.counts()
    n_actions = episodes.shape[0] * episodes.shape[1]
    synops_step = float(counts.synops.sum())
    peaks = emu.peaks()
    # The input layer's state is c * obs, which the host's saturation bounds by construction.
    states = peaks["state"][1:] if net.layers[0].neuron == DELTA else peaks["state"]
    return {
        "episodes": int(len(episodes)),
        "steps": int(episodes.shape[1]),
        "action_error": _error(err),
        **({} if finest is None else {"added_error": _error(np.abs(actions - finest))}),
        "violations": {
            name: {"messages": int(m), "states": int(s)}
            for name, m, s in zip(
                limits.names, limits.messages.sum(axis=1), limits.states.sum(axis=1), strict=True
            )
        },
        "violations_total": int(limits.total().sum()),
        "peak_fraction": float(max(peaks["message"].max() / fp.MESSAGE_LIMIT, states.max() / fp.STATE_LIMIT)),
        "saturated_fraction": float(emu.saturated / (n_actions * episodes.shape[2])),
        "synops_per_lava_step": synops_step,
        "synops_per_action": synops_step * counts.inferences / n_actions,
        "synops_fraction": counts.synops_fraction,
        "vth_mant": [layer.vth_mant for layer in net.layers if layer.neuron == SIGMA_DELTA],
    }


def meets(run: dict, budget: float) -> bool:
    """A check run whose thresholds add at most ``budget`` (p99) and that keeps every limit."""
    return run["violations_total"] == 0 and run["added_error"]["p99"] <= budget


def fit_thresholds(
    evaluate: Callable[[tuple[int, ...]], dict], n_hidden: int, budget: float
) -> tuple[tuple[int, ...], list[dict]]:
    """The error-budget thresholds (module docstring): per hidden layer vThMant, and every check run tried.

    ``evaluate`` maps per-layer vThMants to a ``check_run`` with its ``added_error``."""
    tried: dict[tuple[int, ...], dict] = {}

    def ok(mants: tuple[int, ...]) -> bool:
        if mants not in tried:
            tried[mants] = evaluate(mants)
        return meets(tried[mants], budget)

    # Every uniform rung: under the chip's SigmaDelta model each message drops its low bits, so fewer
    # messages can mean less drift, and the error need not grow with the threshold.
    uniform = [(THRESHOLD_LADDER[i],) * n_hidden for i in range(len(THRESHOLD_LADDER))]
    good = [i for i, m in enumerate(uniform) if ok(m)]
    if not good:  # every rung breaks a limit: the refusal that follows names it
        return uniform[0], list(tried.values())
    lo = good[-1]
    rungs = [lo] * n_hidden
    for i in range(n_hidden):
        while rungs[i] + 1 < len(THRESHOLD_LADDER):
            trial = rungs.copy()
            trial[i] += 1
            if not ok(tuple(THRESHOLD_LADDER[r] for r in trial)):
                break
            rungs = trial
    return tuple(THRESHOLD_LADDER[r] for r in rungs), list(tried.values())


def balance(weights, biases, scales: Scales, obs: np.ndarray, head: str) -> Scales:
    """The balanced scales (module docstring) of ``scales`` on the saturated fit observations ``obs``."""
    obs = obs[:: max(1, len(obs) // 4000)]  # the error of a few thousand observations decides as well
    finish = np.tanh if head == "tanh" else (lambda a: a)
    truth = finish(float_layers(weights, biases, obs)[-1] + biases[-1])

    def error(factors) -> float:
        trial = Scales(
            scales.input_gain,
            tuple(h * f for h, f in zip(scales.hidden, factors, strict=True)),
            scales.output,
        )
        sw, sb = apply_scales(weights, biases, trial)
        if max(float(np.abs(x).max()) for x in (*sw, *sb)) > fp.WEIGHT_LIMIT - 1 / fp.WEIGHT_SCALE:
            return np.inf
        qw, qb = [fp.quantize_8bit(x) for x in sw], [fp.quantize_8bit(x) for x in sb]
        y = float_layers(qw, [*qb, np.zeros(len(biases[-1]))], obs * scales.input_gain)[-1]
        return float(np.abs(finish(y / scales.output + biases[-1]) - truth).mean())

    factors = [1.0] * len(scales.hidden)
    best = error(factors)
    for _ in range(2):
        for layer in range(len(factors)):
            for f in BALANCE_FACTORS:
                trial = [*factors[:layer], f, *factors[layer + 1 :]]
                e = error(trial)
                if e < best:
                    best, factors = e, trial
    return Scales(
        scales.input_gain, tuple(h * f for h, f in zip(scales.hidden, factors, strict=True)), scales.output
    )
