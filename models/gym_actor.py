"""A Gymnasium task's ReLU actor as a file of plain tensors: saved by ``neuroflyer train --env``, read back with
``torch.load(weights_only=True)``.

The file is a dict::

    {"actor_state_dict": {"0.weight": ..., "0.bias": ..., ...},     # Linear i at index 2 i (ReLU between)
     "neuroflyer": {"env": "Hopper-v4", "obs_dim": 11, "hidden_dims": [64, 64], "action_dim": 3,
                    "activation": "relu", "command": ..., "seed": ..., "iteration": ...,
                    "head": "tanh"}}                          # optional: nn.Tanh after the last Linear

The observation normaliser is already folded into the first Linear (``neuroflyer.models.actor.fold_normalizer``),
so the actor maps raw observations to actions before clipping, as the SDNN conversion needs.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from neuroflyer.models.actor import ACTIVATION
from neuroflyer.models.checkpoint_state import CheckpointError

HEADS = ("", "tanh")
"""What the actor may end in after its last Linear (the ``neuroflyer`` block's ``head``; absent: "")."""


def make_mlp(obs_dim: int, hidden_dims, action_dim: int, head: str = "") -> nn.Sequential:
    """Linear + ReLU per hidden layer and a linear output (rsl-rl's ``ActorCritic.actor`` layout), then
    ``nn.Tanh`` for ``head="tanh"`` (an actor of SB3's TD3 or SAC, ``neuroflyer.models.sb3_actor``)."""
    if head not in HEADS:
        raise ValueError(f"head must be one of {HEADS}, got {head!r}")
    layers: list[nn.Module] = []
    dims = (obs_dim, *hidden_dims)
    for d_in, d_out in zip(dims[:-1], dims[1:], strict=True):
        layers += [nn.Linear(d_in, d_out), nn.ReLU()]
    layers.append(nn.Linear(dims[-1], action_dim))
    if head == "tanh":
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def save_gym_actor(actor: nn.Sequential, path: str | Path, info: dict) -> bytes:
    """The bytes of the actor file (``info`` is the ``neuroflyer`` block: plain text and numbers only)."""
    import io

    buffer = io.BytesIO()
    state = {k: v.detach().clone().cpu() for k, v in actor.state_dict().items()}
    torch.save({"actor_state_dict": state, "neuroflyer": dict(info)}, buffer)
    data = buffer.getvalue()
    if path is not None:
        from neuroflyer import atomic

        atomic.write_bytes(Path(path), data)
    return data


def load_gym_actor(path: str | Path) -> tuple[nn.Sequential, dict]:
    """The actor (eval mode) and its ``neuroflyer`` block; ``CheckpointError`` in one line if ``path`` is not
    an actor file of ``neuroflyer train --env``."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"actor file {path} {'is a directory' if path.is_dir() else 'does not exist'}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several unrelated types for corrupt or unsafe files
        raise CheckpointError(f"{path} is not a readable actor file ({type(exc).__name__}: {exc})") from exc
    state = data.get("actor_state_dict") if isinstance(data, dict) else None
    info = data.get("neuroflyer") if isinstance(data, dict) else None
    if not isinstance(state, dict) or not isinstance(info, dict):
        raise CheckpointError(f"{path}: not an actor file of `neuroflyer train --env` (no actor_state_dict)")
    if info.get("activation") != ACTIVATION:
        raise CheckpointError(f"{path}: actor activation is {info.get('activation')!r}, not {ACTIVATION!r}")
    try:
        sizes = int(info["obs_dim"]), [int(d) for d in info["hidden_dims"]], int(info["action_dim"])
        actor = make_mlp(*sizes, head=info.get("head", ""))
        actor.load_state_dict(state)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        reason = (str(exc).strip().splitlines() or [repr(exc)])[0]
        raise CheckpointError(
            f"{path}: its layers do not match its sizes ({type(exc).__name__}: {reason})"
        ) from exc
    return actor.eval(), dict(info)
