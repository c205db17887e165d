"""The policy network: a ReLU MLP 12 -> 64 -> 64 -> 6, and loading it from an rsl-rl checkpoint.

The architecture is fixed because the Sigma-Delta conversion maps each ``Linear`` + ``ReLU`` onto one netx
SigmaDelta layer and the last ``Linear`` onto the Sigma output layer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from neuroflyer.envs import ACTION_DIM, OBS_DIM, Controller
from neuroflyer.models.checkpoint_file import load_checkpoint_file
from neuroflyer.models.checkpoint_state import CheckpointError, check_structure
from neuroflyer.paths import file_sha256, not_a_file

HIDDEN_DIMS = (64, 64)
ACTIVATION = "relu"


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


def fold_normalizer(actor: nn.Sequential, mean: torch.Tensor, std: torch.Tensor) -> None:
    """Fold ``(x - mean) / std`` into the first Linear layer in place (the SDNN cannot carry it separately)."""
    first = actor[0]
    with torch.no_grad():
        w = first.weight / std.unsqueeze(0)
        first.bias.copy_(first.bias - w @ mean)
        first.weight.copy_(w)


def describe_actor(actor: nn.Module) -> dict:
    """The architecture of an actor as it is, for the checkpoint's ``neuroflyer`` block: sizes and activation."""
    linears = [m for m in actor.modules() if isinstance(m, nn.Linear)]
    activations = sorted(
        {_ACTIVATION_NAMES.get(type(m), type(m).__name__.lower()) for m in _activations(actor)}
    )
    return {
        "activation": ",".join(activations) or "none",
        "obs_dim": linears[0].in_features,
        "hidden_dims": [m.out_features for m in linears[:-1]],
        "action_dim": linears[-1].out_features,
    }


# rsl-rl's names for torch's activation modules (rsl_rl.utils.get_activation).
_ACTIVATION_NAMES = {
    nn.ELU: "elu",
    nn.SELU: "selu",
    nn.ReLU: "relu",
    nn.CELU: "crelu",
    nn.LeakyReLU: "lrelu",
    nn.Tanh: "tanh",
    nn.Sigmoid: "sigmoid",
}


def _activations(actor: nn.Module) -> list[nn.Module]:
    children = list(actor.children()) if isinstance(actor, nn.Sequential) else []
    return [m for m in children if not isinstance(m, nn.Linear | nn.Identity)]


def read_checkpoint(path: str | Path) -> dict:
    """The dict saved in an rsl-rl checkpoint file, loaded as plain data (``checkpoint_file``), its structure
    checked (``checkpoint_state``), or ``CheckpointError`` saying why it cannot be one."""
    path = Path(path)
    kind = not_a_file(path)
    if kind is not None:
        raise CheckpointError(f"policy checkpoint {path} {kind}")
    ckpt = load_checkpoint_file(path)  # plain data only: nothing in the file runs
    check_structure(ckpt, path)  # before anything is built from it
    return ckpt


def checked_actor_state(ckpt: dict, path: str | Path) -> tuple[dict, dict]:
    """The actor's state dict and the ``neuroflyer`` block, once both say 12-64-64-6 ReLU.

    The weights alone cannot tell ReLU from ELU (stock rsl-rl's default, with the same layers and keys), so the
    activation must be written in the checkpoint: a checkpoint without the block is refused.
    """
    infos = ckpt.get("infos")
    info = infos.get("neuroflyer") if isinstance(infos, dict) else None
    if not isinstance(info, dict) or "activation" not in info:
        raise CheckpointError(
            f"{path} does not say which activation its actor uses (no 'neuroflyer' block, as in checkpoints "
            f"not written by `neuroflyer train`; stock rsl-rl trains ELU); the SDNN conversion needs "
            f"{ACTIVATION!r}"
        )
    config = info.get("config")
    policy = config.get("policy") if isinstance(config, dict) else None
    trained = policy.get("activation") if isinstance(policy, dict) else None
    for activation in (info["activation"], trained):
        if activation not in (None, ACTIVATION):
            raise CheckpointError(
                f"{path}: actor activation is {activation!r}; the SDNN conversion needs {ACTIVATION!r}"
            )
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
    return actor_state, dict(info)


def load_policy(path: str | Path) -> LoadedPolicy:
    """Load the actor from an rsl-rl checkpoint written by ``neuroflyer train``.

    Raises:
        CheckpointError: the file is missing or not a torch checkpoint, or the network is not 12-64-64-6 ReLU
        (including a checkpoint that does not record its activation).
    """
    path = Path(path)
    ckpt = read_checkpoint(path)
    actor_state, info = checked_actor_state(ckpt, path)
    actor = make_actor()
    actor.load_state_dict(actor_state)
    norm = ckpt.get("obs_norm_state_dict")
    if norm:
        eps = 1e-2  # rsl-rl's EmpiricalNormalization default
        fold_normalizer(actor, norm["_mean"].reshape(-1), (norm["_std"].reshape(-1) + eps))
    actor.eval()
    return LoadedPolicy(actor=actor, path=path, sha256=file_sha256(path), info=info)


class ActorController(Controller):
    """The float actor as a batched controller for ``neuroflyer.envs.fly``: actions clipped to [-1, 1].

    ``device`` is the torch device the actor runs on (``cuda`` for the GPU); actions come back to the host.
    """

    def __init__(self, actor: nn.Module, device: str = "cpu"):
        self.device = torch.device(device)
        self.actor = actor.to(self.device)

    def reset(self) -> None:
        """Stateless."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = self.actor(torch.as_tensor(obs, dtype=torch.float32, device=self.device))
        return np.clip(out.cpu().numpy().astype(np.float64), -1.0, 1.0)  # .cpu() waits for a GPU


def load_actor(path: str | Path | None = None) -> nn.Sequential:
    """The float ReLU actor of a ``neuroflyer train`` checkpoint (None: the shipped policy), observation
    normaliser folded in: (N, 12) observations -> (N, 6) actions before clipping. A stable-baselines3 TD3 or
    SAC zip with a [-1, 1] action space gives its deterministic actor, ending in ``nn.Tanh``
    (``neuroflyer.models.sb3_actor``: nothing in the zip runs)."""
    from neuroflyer.models.sb3_actor import is_sb3_zip, load_sb3_actor
    from neuroflyer.models.shipped import DEFAULT_POLICY

    if path is not None and is_sb3_zip(path):
        return load_sb3_actor(path)[0]
    return load_policy(DEFAULT_POLICY if path is None else path).actor
