"""Reading a training checkpoint back to resume it: its config, its architecture and where it left off."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from neuroflyer.compat.rsl_rl import first_iteration
from neuroflyer.models.actor import CheckpointError, checked_actor_state, read_checkpoint
from neuroflyer.train.config import ConfigError, TrainConfig


@dataclass
class TrainingCheckpoint:
    """A checkpoint written by ``neuroflyer train``, checked to be one the project's runner can continue."""

    path: Path
    """The file."""
    config: TrainConfig
    """The configuration it was trained with."""
    first_iteration: int
    """The iteration a resumed run starts with (the one after the checkpoint's)."""
    curriculum: dict | None
    """The curriculum's progress when it was saved; None in checkpoints from before it was recorded."""


def read_training_checkpoint(path: Path) -> TrainingCheckpoint:
    """Raises ``CheckpointError`` with the reason when ``path`` cannot be resumed."""
    ckpt = read_checkpoint(path)
    _, block = checked_actor_state(ckpt, path)
    if "config" not in block:
        raise CheckpointError(
            f"{path}: its 'neuroflyer' block has no 'config', so the run cannot be continued"
        )
    try:
        config = TrainConfig.from_dict(block["config"]).validate()
    except (ConfigError, TypeError, ValueError) as exc:  # also what a section's own checks may raise
        raise CheckpointError(f"{path}: its saved config cannot be used ({exc})") from exc
    try:
        start = first_iteration(ckpt)
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: no valid iteration number ('iter': {ckpt.get('iter')!r})") from exc
    curriculum = block.get("curriculum")
    if curriculum is not None and not _valid_curriculum(curriculum):
        raise CheckpointError(f"{path}: its saved curriculum state {curriculum!r} cannot be read")
    return TrainingCheckpoint(path=path, config=config, first_iteration=start, curriculum=curriculum)


def read_checkpoint_config(path: Path) -> TrainConfig:
    return read_training_checkpoint(path).config


def _valid_curriculum(state) -> bool:
    return (
        isinstance(state, dict)
        and isinstance(state.get("difficulty"), float | int)
        and isinstance(state.get("successes"), list)
    )


def check_resumable(cfg: TrainConfig, saved: TrainConfig) -> None:
    """A resumed run must keep the networks and the environment it was trained with."""
    for section in ("policy", "env", "num_steps_per_env"):
        if getattr(cfg, section) != getattr(saved, section):
            raise CheckpointError(
                f"cannot resume: '{section}' differs from the checkpoint's "
                f"({getattr(saved, section)!r} in the checkpoint, {getattr(cfg, section)!r} requested)"
            )
