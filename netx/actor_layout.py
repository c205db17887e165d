"""What the conversion accepts as an actor: exactly ``nn.Sequential(Linear, ReLU, ..., Linear[, Tanh])``.

Each module's type is checked exactly, not by ``isinstance``: a subclass of ``nn.ReLU`` (or ``nn.Linear``)
may compute something else in its ``forward``, and the conversion would then build the SDNN of another
function. The parameters must be float32, the dtype the SDNN's reference pass runs in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from neuroflyer.netx.errors import NetxError

HEAD_MODULES = {nn.Tanh: "tanh"}
"""The squashing heads an actor may end in, by module type, as the host codec names them."""


@dataclass
class ActorLayout:
    """A ReLU MLP actor's parameters as float64 arrays, and its head."""

    weights: list[np.ndarray]
    """Each Linear's weight, (out, in)."""
    biases: list[np.ndarray]
    """Each Linear's bias, (out,)."""
    head: str
    """The squashing head after the last Linear ("" none, "tanh")."""
    body: nn.Module
    """The actor without its head: what the SDNN computes (the host applies the head)."""

    @property
    def obs_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def action_dim(self) -> int:
        return int(self.weights[-1].shape[0])


def actor_layout(actor) -> ActorLayout:
    """The layout of ``actor``; ``NetxError`` for anything but a float32 Linear-ReLU-...-Linear[-Tanh]."""
    mods = list(actor.children()) if type(actor) is nn.Sequential else []
    kinds = [type(m).__name__ for m in mods] or [type(actor).__name__]
    head = ""
    if mods and type(mods[-1]) in HEAD_MODULES:
        head = HEAD_MODULES[type(mods[-1])]
        mods = mods[:-1]
    layout_ok = len(mods) >= 3 and len(mods) % 2 == 1
    layout_ok = layout_ok and all(type(m) is nn.Linear for m in mods[::2])
    if not layout_ok or not all(type(m) is nn.ReLU for m in mods[1::2]):
        raise NetxError(
            "the SDNN conversion needs a ReLU MLP, an nn.Sequential of exactly nn.Linear and nn.ReLU, "
            f"Linear-ReLU-...-Linear (optionally ending in nn.Tanh); got {kinds}"
        )
    linears = mods[::2]
    for a, b in zip(linears[:-1], linears[1:], strict=True):
        if a.out_features != b.in_features or a.bias is None or b.bias is None:
            raise NetxError(f"actor layers {a} -> {b} do not chain (or lack a bias)")
    dtypes = sorted({str(p.dtype).removeprefix("torch.") for m in linears for p in m.parameters()})
    if dtypes != ["float32"]:
        raise NetxError(
            f"the actor's parameters are {', '.join(dtypes)}; convert needs float32 (actor.float())"
        )
    weights = [m.weight.detach().double().numpy() for m in linears]
    biases = [m.bias.detach().double().numpy() for m in linears]
    body = nn.Sequential(*mods) if head else actor
    return ActorLayout(weights, biases, head, body)


def actor_parameters(actor) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Weights and biases of a ReLU MLP's Linear layers as float64 arrays (``actor_layout``)."""
    layout = actor_layout(actor)
    return layout.weights, layout.biases


def actions_of(module: nn.Module, obs: np.ndarray) -> np.ndarray:
    """``module`` on float observations (n, obs_dim), in float32 as torch runs it, as float64."""
    with torch.no_grad():
        return module(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
