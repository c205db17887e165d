"""The conversion's fine-tuning stage: the ANN's actions distilled into the 8-bit network on the states the
SDNN itself visits (DAgger), on the chip's arithmetic (``chip_model``), for any depth, output range and head.

Round 0 is the converted file. Per round r = 1 .. R (``ConversionRecipe.finetune_rounds``)::

    fly     the network of round r-1 (the bit-exact emulator) through the rollout: the observations it visits
            (and, where the rollout gives one, its closed-loop score)
    label   the ANN's finished actions a* = finish(ANN(x + dither)) on them (head and clip, as the host)
    refit   with ``finetune_refit``, each hidden neuron and output shrunk until its states and messages on
            the episodes trained on are within ``finetune_margin`` of the limits (``refit``)
    train   ``finetune_epochs`` passes of Adam over the fit episodes and every round's flights, minimising
            sum_{e,c} m_ec |a_ec - a*_ec|^2 / (n_out sum m) + w P  (m: 1 where flown, 0 padding)
            with a the chip model's actions (straight-through 8-bit weights and biases, thresholds kept) and
            P the limit penalty (``train.limit_penalty`` on |sigma|, messages and the output sigma beyond
            ``finetune_margin`` of the 24-/16-bit limits), w = ``finetune_penalty``
    check   the exported parameters' check run (``netx.fit.check_run``) on the check episodes, its own
            flights and ``finetune_check_episodes`` more (flown, never trained on)

Kept: round 0 (the converted file), or a later *clean* round (no limit violation and no message or state beyond
``check_margin`` of its limit, on the check episodes and in every flight of its own) with no larger mean |action
error| on the check episodes than round 0 and, where the rollout gives scores, a score within ``SCORE_SLACK``
of round 0's (the mean over its own and its check flights); among those, the one with the smallest mean error.
Where round 0 itself breaks a limit (on the check episodes or in its flights), the clean round of the best
score (without scores: of the smallest mean error) is kept, if there is one. So the stage never returns a network worse
than the unfine-tuned one by those measures unless that one breaks a limit, nor one nearer the limits than the
conversion's own margin.

A rollout is a Gymnasium id or ``gymnasium.Env`` (flown on seeds ``FINETUNE_GYM_SEED0`` onwards, the same
every round, its check flights on ``FINETUNE_CHECK_SEED0`` onwards, its score the mean return), or a callable
``rollout(controller) -> observations`` that flies a controller (``reset()``, then (N, obs_dim) ->
(N, action_dim); N robots, ``controller.batch``: ``finetune_episodes``, or ``finetune_check_episodes`` for the
check flights) and returns what it saw: an (E, T, obs_dim) array, a list of (T_i, obs_dim) arrays, or either
with a score, ``(observations, score)``, higher better.
"""

from __future__ import annotations

import dataclasses
import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.actor_layout import actions_of
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.finetune.chip_model import ChipParams, ChipSdnn, dithered, quantized_inputs
from neuroflyer.netx.finetune.netx_file import chip_controller
from neuroflyer.netx.finetune.refit import refit
from neuroflyer.netx.finetune.train import limit_penalty, train_epochs
from neuroflyer.netx.sigma_delta import is_corrected

SCORE_SLACK = 0.01
"""Fraction of round 0's |score| a kept round's closed-loop score may fall below it (a few episodes' returns
scatter by about that much: Hopper's 4 episodes moved by 0.3 % between rounds of one open-loop error)."""
FINETUNE_GYM_SEED0 = 2_000_000
"""First seed a Gymnasium rollout flies: away from the held-out episodes (100000 on) and from ``eval --env``'s
calibration (1000000 on)."""
FINETUNE_CHECK_SEED0 = 3_000_000
"""First seed of a Gymnasium rollout's check flights (``finetune_check_episodes``), away from the others."""


@dataclass
class DistilResult:
    """What ``distil`` returns."""

    params: ChipParams
    """The kept round's parameters."""
    kept_round: int = 0
    """The round ``params`` are (0: the converted file's)."""
    history: list[dict] = field(default_factory=list)
    """Per round: its training loss, check-episode error and violations, score, wall time."""


@dataclass
class Flight:
    """What flying one network through a rollout gave."""

    observations: list[np.ndarray]
    """The observation sequences flown, (T_i, obs_dim) each."""
    score: float | None
    """The rollout's score (higher better), or None."""
    violations: int
    """Messages beyond 16 bits and states beyond 24 bits the emulator counted."""
    peak: float
    """Largest |message| or |state| of a hidden or output layer, as a fraction of its limit."""


Rollout = Callable[[ChipParams, int], Flight]
"""Parameters and a number of episodes (0: the rollout's own, ``finetune_episodes``; else check flights) ->
the flight."""


def distil(
    body,
    params: ChipParams,
    fit_episodes: list[np.ndarray],
    check,
    recipe,
    rollout=None,
    latent=None,
    progress=None,
) -> DistilResult:
    """Fine-tune ``params`` (a converted file's, ``netx_file.read_params``) to the pre-head torch module
    ``body`` (module docstring). ``fit_episodes``: (T_i, obs_dim) observation sequences trained on from round
    1; ``check(params) -> check_run dict``; ``rollout``: see the module docstring (None: no flights);
    ``latent``: the scaled float weights and hidden biases before their 8-bit rounding, where the
    straight-through weights start (each where it rounds to ``params``' own)."""
    from neuroflyer.models.threads import torch_threads

    fly = rollout_of(rollout, recipe.finetune_episodes, recipe.sigma_delta)
    start = params
    if latent is not None:
        # A weight near the middle of two 8-bit steps then flips with a small step of its gradient; started
        # on the grid, every weight needs half a step (Adam moves all of them alike) and they flip together.
        # Where the file rounded otherwise (float32's rounding at a midpoint), its own value is the start.
        own = [*params.weights, *params.biases]
        floats = [
            np.where(fp.quantize_8bit(a) == b, a, b)
            for a, b in zip([*latent[0], *latent[1]], own, strict=True)
        ]
        start = dataclasses.replace(
            params, weights=floats[: len(params.weights)], biases=floats[len(params.weights) :]
        )
    with torch_threads(1):  # the result is then the same on any machine with this torch build
        return _distil(
            body, params, start, list(fit_episodes), check, recipe, fly, progress or (lambda s: None)
        )


def _distil(body, params, start, data, check, recipe, fly: Rollout | None, progress) -> DistilResult:
    torch.manual_seed(0)
    model = ChipSdnn(start, corrected=is_corrected(recipe.sigma_delta), learn_thresholds=False)
    opt = torch.optim.Adam([*model.weights, *model.biases, model.output_bias], lr=recipe.finetune_lr)
    candidates, history = [params], [_entry(0, check(params))]
    # Penalised below the limits (finetune_margin of them): the flights of a fine-tuned network reach beyond
    # what it was trained on, and a round is kept only within check_margin of them.
    targets = (recipe.finetune_margin * fp.STATE_LIMIT, recipe.finetune_margin * fp.MESSAGE_LIMIT)
    progress(_line(history[0]))
    for r in range(1, recipe.finetune_rounds + 1):
        t0 = time.perf_counter()
        if fly is not None:
            data += judge_flights(history[-1], candidates[-1], fly, recipe.finetune_check_episodes)
            progress(_flight_line(history[-1]))
        x, target, mask = training_batch(data, params, body)
        per_step = mask.sum()
        shrunk = refit(model, x, *targets) if recipe.finetune_refit else []

        def loss_of(out, idx, target=target, mask=mask):
            sq = ((out["actions"] - target[idx]) ** 2).mean(dim=2)
            pen = limit_penalty(out, *targets, pre_activations=True)
            return (sq * mask[idx]).sum() / mask[idx].sum() + recipe.finetune_penalty * pen

        losses = train_epochs(model, opt, x, loss_of, recipe.finetune_epochs, recipe.finetune_batch)
        candidates.append(model.exported())
        history.append(_entry(r, check(candidates[-1]), loss=float(np.mean(losses)), steps=int(per_step)))
        history[-1]["loss_first"], history[-1]["loss_last"] = float(losses[0]), float(losses[-1])
        history[-1]["refit_neurons"] = shrunk
        history[-1]["wall_s"] = time.perf_counter() - t0
        progress(_line(history[-1]))
    if fly is not None and recipe.finetune_rounds:
        judge_flights(history[-1], candidates[-1], fly, recipe.finetune_check_episodes)
        progress(_flight_line(history[-1]))
    kept = best_round(history, recipe.check_margin)
    return DistilResult(params=candidates[kept], kept_round=kept, history=history)


def judge_flights(entry: dict, params: ChipParams, fly: Rollout, check_episodes: int) -> list[np.ndarray]:
    """Fly ``params`` through the rollout and ``check_episodes`` check flights (round 0's too: its score is
    the one a later round's is compared with); record in ``entry`` the score (their mean), the violations and
    the peak fraction of all of them. Returns the rollout's own observations (the next round trains on them)."""
    own = fly(params, 0)
    flown = [own]
    if check_episodes:
        flown.append(fly(params, check_episodes))
    scores = [f.score for f in flown]
    weights = [len(f.observations) for f in flown]
    entry["score"] = None if None in scores else float(np.average(scores, weights=weights))
    entry["flight_violations"] = sum(f.violations for f in flown)
    entry["flight_peak"] = max(f.peak for f in flown)
    entry["flight_episodes"] = sum(weights)
    return own.observations


def best_round(history: list[dict], margin: float = 1.0) -> int:
    """The kept round (module docstring) of ``history``'s entries; ``margin``: the recipe's ``check_margin``."""
    base = history[0]
    scored = all(h.get("score") is not None for h in history)
    floor = base["score"] - SCORE_SLACK * abs(base["score"]) if scored else None

    def clean(h: dict) -> bool:
        return h["violations_total"] == 0 and h.get("flight_violations", 0) == 0

    clean_rounds = [
        h["round"]
        for h in history[1:]
        if clean(h) and max(h.get("peak_fraction", 0.0), h.get("flight_peak", 0.0)) <= margin
    ]
    if not clean(base) and clean_rounds:  # a limit is a bound the chip computes within, not a score to trade
        if scored:
            return max(clean_rounds, key=lambda r: history[r]["score"])
        return min(clean_rounds, key=lambda r: history[r]["error_mean"])
    ok = [0] + [
        r
        for r in clean_rounds
        if history[r]["error_mean"] <= base["error_mean"] and (not scored or history[r]["score"] >= floor)
    ]
    return min(ok, key=lambda r: history[r]["error_mean"])


def training_batch(data: list[np.ndarray], params: ChipParams, body):
    """The episodes ``data`` padded to one length (each held at its last observation): the chip model's input
    integers (E, P + K T, n_in), the ANN's finished actions on the dithered observations (E, T, n_out) and
    the mask of flown steps (E, T)."""
    length = max(len(d) for d in data)
    obs = np.stack([np.concatenate([d, np.repeat(d[-1:], length - len(d), 0)]) for d in data])
    mask = np.stack([np.arange(length) < len(d) for d in data]).astype(np.float64)
    seen = dithered(obs, params)
    pre = actions_of(body, seen.reshape(-1, obs.shape[2])).reshape(*obs.shape[:2], -1)
    target = params.codec.finish(pre)
    x = torch.from_numpy(quantized_inputs(obs, params))
    return x, torch.from_numpy(np.ascontiguousarray(target)), torch.from_numpy(mask)


def rollout_of(rollout, episodes: int, sigma_delta: str) -> Rollout | None:
    """``rollout`` (module docstring) as a ``Rollout`` of ``episodes`` episodes a round."""
    if rollout is None:
        return None
    if isinstance(rollout, str) or _is_gym_env(rollout):
        return _gym_rollout(rollout, episodes, sigma_delta)
    if not callable(rollout):
        raise NetxError(f"rollout must be a Gymnasium id or Env, or a callable, got {type(rollout).__name__}")

    def fly(params: ChipParams, n: int = 0) -> Flight:
        controller = chip_controller(params, n or episodes, sigma_delta, track_peaks=True)
        seen, score = flights(rollout(controller), params)
        return Flight(seen, score, _violations([controller]), _peak([controller]))

    return fly


def _gym_rollout(env, episodes: int, sigma_delta: str) -> Rollout:
    from neuroflyer.envs.gym_env import fly_gym

    def fly(params: ChipParams, n: int = 0) -> Flight:
        first = FINETUNE_CHECK_SEED0 if n else FINETUNE_GYM_SEED0
        seeds = list(range(first, first + (n or episodes)))
        if isinstance(env, str):
            controllers = [chip_controller(params, len(seeds), sigma_delta, track_peaks=True)]
            flown = fly_gym(controllers[0], env, seeds)
        else:  # one instance flies one episode at a time
            controllers = [chip_controller(params, 1, sigma_delta, track_peaks=True) for _ in seeds]
            flown = [fly_gym(c, env, [s])[0] for c, s in zip(controllers, seeds, strict=True)]
        score = float(np.mean([e.return_ for e in flown]))
        return Flight([e.observations for e in flown], score, _violations(controllers), _peak(controllers))

    return fly


def _violations(controllers) -> int:
    """Every message beyond 16 bits and state beyond 24 bits the controllers' emulators counted since reset."""
    return sum(int(r.get("limit_violations", 0)) for c in controllers for r in c.episode_counts())


def _peak(controllers) -> float:
    """The largest |message| or |state| the controllers' emulators recorded in the layers fine-tuning changes
    (hidden and output; the input's are the host's, the same every round), as a fraction of its limit."""
    peak = 0.0
    for c in controllers:
        p = c.emulator.peaks()
        peak = max(peak, p["message"][1:].max() / fp.MESSAGE_LIMIT, p["state"][1:].max() / fp.STATE_LIMIT)
    return float(peak)


def _is_gym_env(obj) -> bool:
    return hasattr(obj, "reset") and hasattr(obj, "step") and hasattr(obj, "observation_space")


def flights(result, params: ChipParams) -> tuple[list[np.ndarray], float | None]:
    """A callable rollout's answer as observation sequences and a score; ``NetxError`` for anything else."""
    score = None
    if isinstance(result, tuple) and len(result) == 2:
        result, score = result
        if isinstance(score, bool) or not isinstance(score, numbers.Real) or not np.isfinite(score):
            raise NetxError(f"a rollout's score must be a finite number, got {score!r}")
        score = float(score)
    seqs = list(result) if isinstance(result, list | tuple) else None
    if seqs is None:
        arr = np.asarray(result)
        seqs = list(arr) if arr.ndim == 3 else [arr]
    n_in = params.weights[0].shape[1]
    out = []
    for s in seqs:
        a = np.asarray(s)
        if a.dtype.kind not in "iuf" or a.ndim != 2 or a.shape[1] != n_in or not len(a):
            raise NetxError(f"a rollout must return (steps, {n_in}) observations per episode, got {a.shape}")
        if not np.isfinite(a).all():
            raise NetxError("a rollout returned non-finite observations")
        out.append(a.astype(np.float64))
    if not out:
        raise NetxError("a rollout returned no episode")
    return out, score


def _entry(r: int, run: dict, **extra) -> dict:
    err = run["action_error"]
    return {
        "round": r,
        "error_mean": err["mean"],
        "error_p99": err["p99"],
        "violations_total": run["violations_total"],
        "peak_fraction": run["peak_fraction"],
        "synops_per_lava_step": run["synops_per_lava_step"],
        "score": None,
        **extra,
    }


def _flight_line(h: dict) -> str:
    score = "" if h["score"] is None else f"score {h['score']:.1f}, "
    return (
        f"finetune: round {h['round']} flights ({h['flight_episodes']} episodes): {score}"
        f"{h['flight_violations']} violations, peak {h['flight_peak']:.2f} of a limit"
    )


def _line(h: dict) -> str:
    loss = f"loss {h['loss']:.2e} " if "loss" in h else ""
    return (
        f"finetune: round {h['round']} {loss}check error mean {h['error_mean']:.4f} p99 {h['error_p99']:.4f}, "
        f"{h['violations_total']} violations"
    )


def finetune_stage(body, out_path, meta, cal, check, recipe, rollout=None, latent=None):
    """The conversion's finetune stage on the file at ``out_path`` (its host codec ``meta.codec``, the trim's
    included): the kept round written back there. ``cal``: the ``netx.fit.Calibration``; ``check(net, meta)``:
    the conversion's check run. Returns the file's metadata, the kept parameters and the report's block."""
    from neuroflyer.netx.finetune.netx_file import metadata_of, network_of, read_params, write_params

    params, _ = read_params(out_path)
    params = dataclasses.replace(params, codec=meta.codec)
    n_in = cal.fit.shape[1]
    fit = [cal.fit] if cal.fit_length is None else list(cal.fit.reshape(-1, cal.fit_length, n_in))
    result = distil(
        body, params, fit, lambda p: check(network_of(p), metadata_of(p)), recipe, rollout, latent
    )
    if result.kept_round:
        meta = write_params(result.params, meta, out_path)
    block = {"kept_round": result.kept_round, "history": result.history}
    return meta, result.params, block
