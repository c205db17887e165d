"""Reading a training checkpoint back to resume it: its config, its architecture and where it left off."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from neuroflyer.compat.rsl_rl import first_iteration
from neuroflyer.models.actor import CheckpointError, checked_actor_state, read_checkpoint
from neuroflyer.models.checkpoint_state import check_optimizer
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
    state: dict
    """The checkpoint's dict as read (plain data, checked); what the runner is resumed from."""


def read_training_checkpoint(path: Path) -> TrainingCheckpoint:
    """Raises ``CheckpointError`` with the reason when ``path`` cannot be resumed."""
    ckpt = read_checkpoint(path)
    _, block = checked_actor_state(ckpt, path)
    for name in ("optimizer_state_dict", "iter"):
        if name not in ckpt:
            raise CheckpointError(f"{path}: no {name!r}, so the run cannot be continued")
    check_optimizer(ckpt["optimizer_state_dict"], list(ckpt["model_state_dict"].values()), path)
    if "config" not in block:
        raise CheckpointError(
            f"{path}: its 'neuroflyer' block has no 'config', so the run cannot be continued"
        )
    try:
        config = TrainConfig.from_dict(block["config"])
        check_types(config, TrainConfig(), "config")
        config.validate()
    except (ConfigError, TypeError, ValueError) as exc:  # also what a section's own checks may raise
        raise CheckpointError(f"{path}: its saved config cannot be used ({exc})") from exc
    _check_hyperparameters(config, path)
    model = ckpt["model_state_dict"]
    critic = [
        tuple(v.shape)[0] for k, v in model.items() if k.startswith("critic.") and k.endswith(".weight")
    ]
    if "std" not in model or critic[:-1] != list(config.policy.critic_hidden_dims):
        raise CheckpointError(
            f"{path}: its networks (critic widths {critic[:-1]}, noise {'std' if 'std' in model else 'log_std'}) "
            f"are not those its config builds (critic {list(config.policy.critic_hidden_dims)}, std)"
        )
    try:
        start = first_iteration(ckpt)
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: no valid iteration number ('iter': {ckpt.get('iter')!r})") from exc
    curriculum = block.get("curriculum")
    if curriculum is not None and not _valid_curriculum(curriculum):
        raise CheckpointError(f"{path}: its saved curriculum state {curriculum!r} cannot be read")
    return TrainingCheckpoint(
        path=path, config=config, first_iteration=start, curriculum=curriculum, state=ckpt
    )


def check_types(value, default, where: str) -> None:
    """Raise ``ConfigError`` unless ``value`` (a config dataclass) has, field by field, the types of
    ``default`` (the same class as constructed): bools as bools, whole numbers as ints, finite floats, text,
    lists of those, nested sections recursively. A field whose default is None takes anything."""
    if dataclasses.is_dataclass(default):
        if type(value) is not type(default):
            raise ConfigError(f"{where} must be a {type(default).__name__} section, got {_shown(value)}")
        for f in dataclasses.fields(default):
            check_types(getattr(value, f.name), getattr(default, f.name), f"{where}.{f.name}")
    elif isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {_shown(value)}")
    elif isinstance(default, int):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{where} must be a whole number, got {_shown(value)}")
    elif isinstance(default, float):
        if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
            raise ConfigError(f"{where} must be a finite number, got {_shown(value)}")
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be text, got {_shown(value)}")
    elif isinstance(default, list | tuple):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list, got {_shown(value)}")
        if default:
            for i, item in enumerate(value):
                check_types(item, default[0], f"{where}[{i}]")


def _check_hyperparameters(cfg: TrainConfig, path: Path) -> None:
    """PPO's settings within the ranges rsl-rl can run."""
    alg, policy = cfg.algorithm, cfg.policy
    checks = {
        "algorithm.learning_rate": 0 < alg.learning_rate <= 1,
        "algorithm.gamma": 0 <= alg.gamma <= 1,
        "algorithm.lam": 0 <= alg.lam <= 1,
        "algorithm.clip_param": 0 < alg.clip_param <= 10,
        "algorithm.num_learning_epochs": 1 <= alg.num_learning_epochs <= 1000,
        "algorithm.num_mini_batches": 1 <= alg.num_mini_batches <= cfg.num_envs * cfg.num_steps_per_env,
        "algorithm.max_grad_norm": 0 < alg.max_grad_norm,
        "algorithm.desired_kl": 0 < alg.desired_kl,
        "policy.init_noise_std": 0 < policy.init_noise_std,
        "policy.critic_hidden_dims": all(1 <= d <= 4096 for d in policy.critic_hidden_dims),
    }
    for name, ok in checks.items():
        if not ok:
            raise CheckpointError(
                f"{path}: its saved config's {name} is out of range ({_shown(_field(cfg, name))})"
            )


def _field(cfg, dotted: str):
    value = cfg
    for part in dotted.split("."):
        value = getattr(value, part)
    return value


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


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
