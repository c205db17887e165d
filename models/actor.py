"""The policy network: a ReLU MLP 12 -> 64 -> 64 -> 6, and loading it from an rsl-rl checkpoint.

The architecture is fixed because the Sigma-Delta conversion maps each ``Linear`` + ``ReLU`` onto one netx
SigmaDelta layer and the last ``Linear`` onto the Sigma output layer.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from neuroflyer.envs import ACTION_DIM, OBS_DIM
from neuroflyer.errors import NeuroflyerError

HIDDEN_DIMS = (64, 64)
ACTIVATION = "relu"


class CheckpointError(NeuroflyerError, ValueError):
    """A policy checkpoint that is missing, unreadable or of the wrong architecture."""


def make_actor(hidden_dims: tuple[int, ...] = HIDDEN_DIMS) -> nn.Sequential:
    """The actor as rsl-rl 2.3.3's ``ActorCritic`` lays it out (so state-dict keys line up)."""
    layers: list[nn.Module] = []
    dims = (OBS_DIM, *hidden_dims)
    for d_in, d_out in zip(dims[:-1], dims[1:], strict=False):
        layers += [nn.Linear(d_in, d_out), nn.ReLU()]
    layers.append(nn.Linear(dims[-1], ACTION_DIM))
    return nn.Sequential(*layers)


@dataclass
class LoadedPolicy:
    """An actor read from disk, with observation normalisation (if any) already folded into layer 0."""

    actor: nn.Sequential
    """The 12-64-64-6 ReLU actor in eval mode; maps scaled observations to actions before clipping."""
    path: Path
    """Where the checkpoint was read from."""
    sha256: str
    """Hash of the checkpoint file, written into exported netx files to tie them to their source."""
    info: dict = field(default_factory=dict)
    """The ``neuroflyer`` block saved with the checkpoint (architecture, training command, seed, ...)."""


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fold_normalizer(actor: nn.Sequential, mean: torch.Tensor, std: torch.Tensor) -> None:
    """Fold ``(x - mean) / std`` into the first Linear layer in place (the SDNN cannot carry it separately)."""
    first = actor[0]
    with torch.no_grad():
        w = first.weight / std.unsqueeze(0)
        first.bias.copy_(first.bias - w @ mean)
        first.weight.copy_(w)


def load_policy(path: str | Path) -> LoadedPolicy:
    """Load the actor from an rsl-rl checkpoint written by ``neuroflyer train``.

    Raises:
        CheckpointError: the file is missing or not a torch checkpoint, or the network is not 12-64-64-6 ReLU.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"policy checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises several unrelated types for corrupt files
        raise CheckpointError(
            f"{path} is not a readable torch checkpoint ({type(exc).__name__}: {exc})"
        ) from exc
    if not isinstance(ckpt, dict) or "model_state_dict" not in ckpt:
        raise CheckpointError(f"{path} is not an rsl-rl checkpoint (no 'model_state_dict')")
    info = dict((ckpt.get("infos") or {}).get("neuroflyer", {}))
    activation = info.get("activation", ACTIVATION)
    if activation != ACTIVATION:
        raise CheckpointError(f"{path}: actor activation is {activation!r}; the SDNN conversion needs 'relu'")
    actor_state = {
        k[len("actor.") :]: v for k, v in ckpt["model_state_dict"].items() if k.startswith("actor.")
    }
    shapes = {k: tuple(v.shape) for k, v in actor_state.items()}
    expected = {k: tuple(v.shape) for k, v in make_actor().state_dict().items()}
    if shapes != expected:
        raise CheckpointError(
            f"{path}: actor is not {OBS_DIM}-{'-'.join(map(str, HIDDEN_DIMS))}-{ACTION_DIM} "
            f"(found layers {shapes}, expected {expected})"
        )
    actor = make_actor()
    actor.load_state_dict(actor_state)
    norm = ckpt.get("obs_norm_state_dict")
    if norm:
        eps = 1e-2  # rsl-rl's EmpiricalNormalization default
        fold_normalizer(actor, norm["_mean"].reshape(-1), (norm["_std"].reshape(-1) + eps))
    actor.eval()
    return LoadedPolicy(actor=actor, path=path, sha256=file_sha256(path), info=info)


class ActorController:
    """The float actor as a batched controller for ``neuroflyer.envs.fly``: actions clipped to [-1, 1]."""

    def __init__(self, actor: nn.Module):
        self.actor = actor

    def reset(self) -> None:
        """Stateless."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = self.actor(torch.as_tensor(obs, dtype=torch.float32))
        return np.clip(out.numpy().astype(np.float64), -1.0, 1.0)
