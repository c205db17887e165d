"""The conversion's fine-tuning stage: the ANN's actions distilled into the 8-bit network on the states the
SDNN itself visits (DAgger), on the chip's arithmetic (``chip_model``), for any depth, output range and head.

Round 0 is the converted file. Per round r = 1 .. R (``ConversionRecipe.finetune_rounds``)::

    fly     the network of round r-1 (the bit-exact emulator) through the rollout: the observations it visits
            (and, where the rollout gives one, its closed-loop score)
    label   the ANN's finished actions a* = finish(ANN(x + dither)) on them (head and clip, as the host)
    train   ``finetune_epochs`` passes of Adam over the fit episodes and every round's flights, minimising
            sum_{e,c} m_ec |a_ec - a*_ec|^2 / (n_out sum m) + the limit penalty  (m: 1 where flown, 0 padding)
            with a the chip model's actions (straight-through 8-bit weights and biases, thresholds kept)
    check   the exported parameters' check run (``netx.fit.check_run``) on the check episodes

Kept: among the rounds with no more limit violations on the check episodes and, where a rollout flies, in
their own flights, no larger mean |action error| on the check episodes than round 0, and, where the rollout
gives scores, a score within ``SCORE_SLACK`` of round 0's, the one with the smallest mean error. Round 0 is
a candidate, so the stage never returns a network worse than the unfine-tuned one by those measures.

A rollout is a Gymnasium id or ``gymnasium.Env`` (flown on seeds ``FINETUNE_GYM_SEED0`` onwards, the same
every round, its score the mean return), or a callable ``rollout(controller) -> observations`` that flies a
controller (``reset()``, then (N, obs_dim) -> (N, action_dim)) of ``finetune_episodes`` robots and returns
what it saw: an (E, T, obs_dim) array, a list of (T_i, obs_dim) arrays, or either with a score,
``(observations, score)``, higher better.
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
from neuroflyer.netx.finetune.train import limit_penalty, train_epochs
from neuroflyer.netx.sigma_delta import is_corrected

SCORE_SLACK = 0.01
"""Fraction of round 0's |score| a kept round's closed-loop score may fall below it (a few episodes' returns
scatter by about that much: Hopper's 4 episodes moved by 0.3 % between rounds of one open-loop error)."""
FINETUNE_GYM_SEED0 = 2_000_000
"""First seed a Gymnasium rollout flies: away from the held-out episodes (100000 on) and from ``eval --env``'s
calibration (1000000 on)."""


@dataclass
class DistilResult:
    """What ``distil`` returns."""

    params: ChipParams
    """The kept round's parameters."""
    kept_round: int = 0
    """The round ``params`` are (0: the converted file's)."""
    history: list[dict] = field(default_factory=list)
    """Per round: its training loss, check-episode error and violations, score, wall time."""


Rollout = Callable[[ChipParams], tuple[list[np.ndarray], float | None, int]]
"""Parameters -> the observation sequences flown, the score (or None) and the flights' limit violations."""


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
    # Penalised only near the limits the check judges (a refit's fraction of them): the scale stage's own
    # targets are below what the SDNN's own flights reach, and their penalty outweighed the action error.
    targets = (recipe.check_margin * fp.STATE_LIMIT, recipe.check_margin * fp.MESSAGE_LIMIT)
    progress(_line(history[0]))
    for r in range(1, recipe.finetune_rounds + 1):
        t0 = time.perf_counter()
        if fly is not None:
            seen, history[-1]["score"], history[-1]["flight_violations"] = fly(candidates[-1])
            data += seen
        x, target, mask = training_batch(data, params, body)
        per_step = mask.sum()

        def loss_of(out, idx, target=target, mask=mask):
            sq = ((out["actions"] - target[idx]) ** 2).mean(dim=2)
            pen = limit_penalty(out, *targets)
            return (sq * mask[idx]).sum() / mask[idx].sum() + pen

        losses = train_epochs(model, opt, x, loss_of, recipe.finetune_epochs, recipe.finetune_batch)
        candidates.append(model.exported())
        history.append(_entry(r, check(candidates[-1]), loss=float(np.mean(losses)), steps=int(per_step)))
        history[-1]["wall_s"] = time.perf_counter() - t0
        progress(_line(history[-1]))
    if fly is not None and recipe.finetune_rounds:
        _, history[-1]["score"], history[-1]["flight_violations"] = fly(candidates[-1])
    kept = best_round(history)
    return DistilResult(params=candidates[kept], kept_round=kept, history=history)


def best_round(history: list[dict]) -> int:
    """The kept round (module docstring) of ``history``'s entries."""
    base = history[0]
    scored = all(h.get("score") is not None for h in history)
    floor = base["score"] - SCORE_SLACK * abs(base["score"]) if scored else None
    ok = [
        h["round"]
        for h in history
        if h["violations_total"] <= base["violations_total"]
        and h.get("flight_violations", 0) <= base.get("flight_violations", 0)
        and h["error_mean"] <= base["error_mean"]
        and (not scored or h["score"] >= floor)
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
    """``rollout`` (module docstring) as a ``Rollout``."""
    if rollout is None:
        return None
    if isinstance(rollout, str) or _is_gym_env(rollout):
        return _gym_rollout(rollout, episodes, sigma_delta)
    if not callable(rollout):
        raise NetxError(f"rollout must be a Gymnasium id or Env, or a callable, got {type(rollout).__name__}")

    def fly(params: ChipParams):
        controller = chip_controller(params, episodes, sigma_delta)
        return *flights(rollout(controller), params), _violations([controller])

    return fly


def _gym_rollout(env, episodes: int, sigma_delta: str) -> Rollout:
    from neuroflyer.envs.gym_env import fly_gym

    seeds = list(range(FINETUNE_GYM_SEED0, FINETUNE_GYM_SEED0 + episodes))

    def fly(params: ChipParams):
        if isinstance(env, str):
            controllers = [chip_controller(params, episodes, sigma_delta)]
            flown = fly_gym(controllers[0], env, seeds)
        else:  # one instance flies one episode at a time
            controllers = [chip_controller(params, 1, sigma_delta) for _ in seeds]
            flown = [fly_gym(c, env, [s])[0] for c, s in zip(controllers, seeds, strict=True)]
        score = float(np.mean([e.return_ for e in flown]))
        return [e.observations for e in flown], score, _violations(controllers)

    return fly


def _violations(controllers) -> int:
    """Every message beyond 16 bits and state beyond 24 bits the controllers' emulators counted since reset."""
    return sum(int(r.get("limit_violations", 0)) for c in controllers for r in c.episode_counts())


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
        "synops_per_lava_step": run["synops_per_lava_step"],
        "score": None,
        **extra,
    }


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
