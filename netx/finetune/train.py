"""Astrobee's DAgger loop (``neuroflyer finetune``): fly the SDNN, label its states with the ANN, train on the
chip's arithmetic, repeat."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.finetune.chip_model import ChipParams, ChipSdnn, dithered, quantized_inputs
from neuroflyer.netx.finetune.rollouts import ann_labels, fly_ann, fly_sdnn, observation_batch
from neuroflyer.netx.frontier import pose_metrics
from neuroflyer.netx.sigma_delta import CHIP, is_corrected

FINETUNE_SEED0 = 20000
"""First fine-tuning episode seed: above calibration (6000+), below evaluation (100000+) and tuning (300000+)."""


@dataclass
class FinetuneConfig:
    """Options of ``neuroflyer finetune``."""

    rounds: int = 8
    """DAgger rounds: each flies the current SDNN, adds its episodes to the data set and trains on all of it."""
    episodes: int = 32
    """Random-goal episodes flown per round (the undock is added to each round)."""
    epochs: int = 4
    """Passes over the aggregated data per round."""
    batch: int = 16
    """Episodes per gradient step."""
    lr: float = 3e-4
    """Adam learning rate of weights and biases (float units; one 8-bit step is 1/32)."""
    threshold_lr: float = 0.0
    """Adam learning rate of the per-layer thresholds (one chip step is 1/64); 0 (the default) keeps each
    layer's threshold, so a file is fine-tuned at the threshold it was converted for."""
    rate_penalty: float = 0.0
    """Weight of the event-rate penalty: mean |graded spike| of the hidden layers (0: none)."""
    tail_weight: float = 12.0
    """Extra weight of the second half of each episode, where the robot holds at the goal."""
    skip_steps: int = 5
    """Control steps at the start of each episode left out of the loss (a ramp inside the episode and the
    Dense delays make the SDNN's first actions differ from the ANN's by design; pre-rolled, the first actions
    are the whole observation's, but 1 fine-tuned the shipped conversion no closer on goals 300000-300099)."""
    episode_steps: int | None = None
    """Control steps per episode flown (None: the environment's 200)."""
    max_rmse_ratio: float = 1.02
    """Trajectory RMSE over the ANN's (position and orientation, on the validation flights) beyond which a round
    is ranked after every round within it (inf: not checked)."""
    action_delays: tuple[int, ...] = ()
    """Action delays (control steps) at which each round's random-goal episodes are flown again, so the ANN
    also labels the states a late command swings the robot through, which nominal flights never visit (none by
    default: rounds are kept by nominal validation, which does not see what they do under delay)."""
    validation: int = 24
    """Random-goal episodes (their own seeds) that pick the best round's parameters."""
    state_target: float = 28.0
    """Penalised above this |state| (24-bit limit 32)."""
    message_target: float = 7.5
    """Penalised above this |message| (16-bit limit 8)."""
    sigma_delta: str = CHIP
    """SigmaDelta model trained and flown on: ``chip`` (lava 0.10.0's stock model) or ``corrected``."""
    seed0: int = FINETUNE_SEED0
    """First episode seed of the fine-tuning data; validation uses the seeds after the last round's."""
    torch_seed: int = 0
    """Seed of the minibatch order."""


@dataclass
class FinetuneResult:
    """What ``finetune`` returns."""

    params: ChipParams
    """The best parameters found (by validation)."""
    history: list[dict] = field(default_factory=list)
    """Per round: training loss, validation medians and limit violations, thresholds, wall time."""
    kept_round: int = 0
    """The round whose parameters ``params`` are (0: the conversion's, when no round did better)."""


def validation_score(episodes) -> tuple[float, dict]:
    """Median final errors combined on the success scale (2 cm ~ 1 deg), and the figures."""
    pos = np.array([e.final_position_m for e in episodes]) * 100
    ang = np.array([e.final_orientation_deg for e in episodes])
    fig = {
        "median_cm": float(np.median(pos)),
        "median_deg": float(np.median(ang)),
        "success": float(np.mean([e.success for e in episodes])),
    }
    return fig["median_cm"] / 2 + fig["median_deg"], fig


def finetune(actor, params: ChipParams, cfg: FinetuneConfig | None = None, progress=print) -> FinetuneResult:
    """Fine-tune ``params`` (from ``read_params`` of an exported file) against ``actor``.

    Runs torch on one thread: the result is then the same on any machine with the same torch build (a
    different summation order can move a weight across a quantization step).
    """
    from neuroflyer.models.threads import torch_threads

    with torch_threads(1):
        return _finetune(actor, params, cfg or FinetuneConfig(), progress)


def _finetune(actor, params: ChipParams, cfg: FinetuneConfig, progress) -> FinetuneResult:
    torch.manual_seed(cfg.torch_seed)
    model = ChipSdnn(params, corrected=is_corrected(cfg.sigma_delta), learn_thresholds=cfg.threshold_lr > 0)
    groups = [{"params": [*model.weights, *model.biases, model.output_bias], "lr": cfg.lr}]
    if cfg.threshold_lr > 0:
        groups.append({"params": [model.thresholds], "lr": cfg.threshold_lr})
    opt = torch.optim.Adam(groups)
    val_seeds = range(
        cfg.seed0 + cfg.rounds * cfg.episodes, cfg.seed0 + cfg.rounds * cfg.episodes + cfg.validation
    )

    def fly_data(p: ChipParams | None, seeds) -> np.ndarray:
        eps = []
        flights = [("random", list(seeds), 0), ("undock", [0], 0)]
        flights += [("random", list(seeds), d) for d in cfg.action_delays]
        for task, s, d in flights:
            eps += (
                fly_ann(actor, task, s, d)
                if p is None
                else fly_sdnn(p, task, s, cfg.sigma_delta, action_delay=d)[0]
            )
        obs = observation_batch(eps)
        return obs[:, : cfg.episode_steps] if cfg.episode_steps else obs

    ann_val = fly_ann(actor, "random", val_seeds)

    def validate(p: ChipParams):
        eps, ctl = fly_sdnn(p, "random", val_seeds, cfg.sigma_delta)
        score, fig = validation_score(eps)
        fig["limit_violations"] = int(ctl.emulator.limit_violations().total().sum())
        pose = pose_metrics(eps, ann_val)
        fig["rmse_ratio"] = (pose["rmse_ratio_position"], pose["rmse_ratio_orientation"])
        # Rounds are ranked by values beyond Loihi 2's 16/24-bit ranges first: a round that leaves them more
        # often than the best so far is never kept, however precise. Then by whether they fly the ANN's
        # trajectories: training for the hold at the goal can cost the manoeuvre (from the third round on, the
        # orientation RMSE rose from 1.003 to 1.025-1.036 times the ANN's on the validation flights).
        off_track = max(fig["rmse_ratio"]) > cfg.max_rmse_ratio
        return (fig["limit_violations"], off_track, score), fig

    best_score, best_fig = validate(params)
    best, kept = params, 0
    history = [{"round": 0, **best_fig, "thresholds": list(params.vth_mant)}]
    progress(
        f"finetune: start   val {best_fig['median_cm']:.3f} cm {best_fig['median_deg']:.3f} deg "
        f"RMSE x{max(best_fig['rmse_ratio']):.3f}"
    )
    data = [fly_data(None, range(cfg.seed0, cfg.seed0 + cfg.episodes))]  # the expert's own states first
    for r in range(1, cfg.rounds + 1):
        t0 = time.perf_counter()
        seeds = range(cfg.seed0 + (r - 1) * cfg.episodes, cfg.seed0 + r * cfg.episodes)
        data.append(fly_data(model.exported(), seeds))
        obs = np.concatenate(data)
        x = torch.from_numpy(quantized_inputs(obs, params))
        # The ANN answers the dithered observation the SDNN sees: labels of the bare one would train the
        # SDNN to ignore the dither, and the dither is what keeps it following small errors.
        target = torch.from_numpy(ann_labels(actor, dithered(obs, params)))
        weights = torch.ones(obs.shape[1], dtype=torch.float64)
        weights[obs.shape[1] // 2 :] += cfg.tail_weight
        weights[: cfg.skip_steps] = 0.0

        def episode_loss(out, idx, target=target, weights=weights):
            loss = ((out["actions"] - target[idx]) ** 2).mean(dim=2) @ weights / weights.sum()
            loss = loss.mean() + limit_penalty(out, cfg.state_target, cfg.message_target)
            if cfg.rate_penalty > 0:
                loss = loss + cfg.rate_penalty * torch.stack([m.abs().mean() for m in out["msgs"]]).mean()
            return loss

        losses = train_epochs(model, opt, x, episode_loss, cfg.epochs, cfg.batch)
        p = model.exported()
        score, fig = validate(p)
        if score < best_score:
            best_score, best, kept = score, p, r
        history.append(
            {
                "round": r,
                "loss": float(np.mean(losses)),
                **fig,
                "thresholds": list(p.vth_mant),
                "wall_s": time.perf_counter() - t0,
            }
        )
        progress(
            f"finetune: round {r} loss {np.mean(losses):.2e} val {fig['median_cm']:.3f} cm "
            f"{fig['median_deg']:.3f} deg ok {100 * fig['success']:.0f} % vThMant {p.vth_mant} "
            f"limit violations {fig['limit_violations']} RMSE x{max(fig['rmse_ratio']):.3f} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
    return FinetuneResult(params=best, history=history, kept_round=kept)


def train_epochs(model: ChipSdnn, opt, x: torch.Tensor, loss_of, epochs: int, batch: int) -> list[float]:
    """``epochs`` passes over the episodes ``x`` (E, T, n_in) in random minibatches of ``batch``: the loss
    ``loss_of(model(x[idx]), idx)`` minimised by ``opt``, thresholds kept >= 0; each step's loss."""
    losses = []
    for _ in range(epochs):
        for idx in torch.randperm(len(x)).split(batch):
            loss = loss_of(model(x[idx]), idx)
            opt.zero_grad()
            loss.backward()
            opt.step()
            with torch.no_grad():
                model.thresholds.clamp_(min=0.0)
            losses.append(float(loss))
    return losses


def limit_penalty(
    out: dict, state_target: float, message_target: float, pre_activations: bool = False
) -> torch.Tensor:
    """Squared excess of hidden states and messages over their targets (keeps Loihi 2's 24/16-bit limits)::

        64 (sum_k mean relu(s_k - S)^2 + mean relu(|m_k| - M)^2) + 64 mean relu(|y| - S)^2

    with s_k the hidden layer's act, or with ``pre_activations`` its |sigma| (a ReLU neuron's sigma far below
    zero breaks the 24-bit state though its act stays 0)."""
    pen = torch.zeros((), dtype=torch.float64)
    states = out["sigmas"] if pre_activations else out["acts"]
    for state, msg in zip(states, out["msgs"], strict=True):
        pen = pen + torch.relu(state.abs() - state_target).pow(2).mean()
        pen = pen + torch.relu(msg.abs() - message_target).pow(2).mean()
    pen = pen + torch.relu(out["y"].abs() - state_target).pow(2).mean()
    return pen * fp.WEIGHT_SCALE
