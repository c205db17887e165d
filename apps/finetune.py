"""``neuroflyer finetune``: convert an actor with the export's levers, then fine-tune the SDNN on the chip's
arithmetic by DAgger from the ANN (``neuroflyer.netx.finetune``), and write an ordinary netx file.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from neuroflyer.apps import bounds
from neuroflyer.netx.errors import NetxError


def add_finetune_args(parser: argparse.ArgumentParser) -> None:
    """The fine-tuning options (defaults: ``neuroflyer.netx.finetune.train.FinetuneConfig``)."""
    from neuroflyer.netx.finetune.train import FinetuneConfig

    d = FinetuneConfig()
    g = parser.add_argument_group("fine-tuning")
    g.add_argument(
        "--rounds", type=bounds.ROUNDS, default=d.rounds, help=f"DAgger rounds (default {d.rounds})"
    )
    g.add_argument(
        "--episodes",
        type=bounds.EPISODES,
        default=d.episodes,
        help=f"random goals flown per round (default {d.episodes})",
    )
    g.add_argument(
        "--epochs", type=bounds.EPOCHS, default=d.epochs, help=f"passes per round (default {d.epochs})"
    )
    g.add_argument(
        "--lr", type=bounds.LEARNING_RATE, default=d.lr, help=f"weight learning rate (default {d.lr:g})"
    )
    g.add_argument(
        "--threshold-lr",
        type=bounds.RATE_OR_OFF,
        default=d.threshold_lr,
        help="learning rate of the per-layer thresholds (1/64 steps, straight through); 0 keeps them "
        f"(default {d.threshold_lr:g})",
    )
    g.add_argument(
        "--rate-penalty",
        type=bounds.LOSS_WEIGHT,
        default=d.rate_penalty,
        help=f"weight of the event-rate penalty (default {d.rate_penalty:g}: none)",
    )
    g.add_argument(
        "--tail-weight",
        type=bounds.LOSS_WEIGHT,
        default=d.tail_weight,
        help=f"extra loss weight of each episode's second half, at the goal (default {d.tail_weight:g})",
    )
    delays = ",".join(map(str, d.action_delays)) or "none"
    g.add_argument(
        "--action-delays",
        type=bounds.optional(bounds.numbers(bounds.DELAY_STEPS), off=("none", "off")),
        default=delays,
        help="comma-separated action delays (control steps) at which each round also flies its random goals, "
        f"or none (default {delays})",
    )
    g.add_argument(
        "--finetune-seed0",
        type=bounds.FIRST_SEED,
        default=d.seed0,
        help=f"first fine-tuning episode seed (default {d.seed0})",
    )


def finetune_config(args: argparse.Namespace, sigma_delta: str):
    from neuroflyer.netx.finetune.train import FinetuneConfig

    cfg = FinetuneConfig(
        rounds=args.rounds,
        episodes=args.episodes,
        epochs=args.epochs,
        lr=args.lr,
        threshold_lr=args.threshold_lr,
        rate_penalty=args.rate_penalty,
        tail_weight=args.tail_weight,
        seed0=args.finetune_seed0,
        action_delays=tuple(int(v) for v in (args.action_delays or "").split(",") if v.strip()),
        sigma_delta=sigma_delta,
    )
    for name in ("rounds", "episodes", "epochs"):
        if getattr(cfg, name) < 1:
            raise NetxError(f"--{name} must be at least 1, got {getattr(cfg, name)}")
    if cfg.lr <= 0 or cfg.threshold_lr < 0 or cfg.rate_penalty < 0 or cfg.tail_weight < 0:
        raise NetxError("--lr must be > 0, --threshold-lr, --rate-penalty and --tail-weight >= 0")
    return cfg


def model_of(args: argparse.Namespace) -> str:
    """The SigmaDelta model to train and fly: the command's ``--sigma-delta`` where it has one, else the chip's."""
    return getattr(args, "sigma_delta", None) or "chip"


def configure(parser: argparse.ArgumentParser) -> None:
    from neuroflyer.apps import export

    export.configure(parser)  # --policy, --out and every conversion option, levers included
    add_finetune_args(parser)


def convert_and_finetune(policy, obs, config, ft_cfg, out: Path, progress=print) -> dict:
    """Convert with ``config`` beside ``out``, fine-tune into ``out``; the fine-tuning block of the report."""
    from neuroflyer.atomic import atomic_path, scratch_path
    from neuroflyer.netx.convert import convert_actor
    from neuroflyer.netx.finetune.pipeline import finetune_file

    out.parent.mkdir(parents=True, exist_ok=True)
    # Both beside ``out``; the converted file is removed, the fine-tuned one renamed to ``out`` when complete.
    with (
        atomic_path(out) as tmp,
        scratch_path(out.with_name(f"{out.stem}.converted{out.suffix}")) as converted,
    ):
        convert_actor(policy.actor, obs, converted, config, policy.sha256, str(policy.path))
        block = finetune_file(policy.actor, converted, tmp, ft_cfg, progress=progress)
    return block


def run(args: argparse.Namespace) -> int:
    from neuroflyer.apps import export
    from neuroflyer.models.actor import load_policy

    config = export.check_arguments(args)
    model = model_of(args)
    config = dataclasses.replace(config, sigma_delta=model)
    ft_cfg = finetune_config(args, model)
    policy = load_policy(args.policy)
    obs = export.calibration_observations(policy.actor, args, config)
    block = convert_and_finetune(policy, obs, config, ft_cfg, Path(args.out))
    last = block["history"][-1]
    best = block["history"][block["kept_round"]]
    print(
        f"wrote {args.out} (from {policy.path}, sha256 {policy.sha256[:12]}; {model} SigmaDelta); "
        f"validation before {block['history'][0]['median_cm']:.3f} cm {block['history'][0]['median_deg']:.3f} deg, "
        f"kept round {best['round']} ({best['median_cm']:.3f} cm {best['median_deg']:.3f} deg; "
        f"last round {last['median_cm']:.3f} cm {last['median_deg']:.3f} deg)"
    )
    return 0
