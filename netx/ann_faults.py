"""The ANN's counterpart: the float32 ReLU actor under ``neuroflyer.netx.faults.ann_schedule``, batched.

Each robot holds its own float32 copy of the actor's Linear layers (the observation normaliser folded in, as
``models.actor.load_actor`` gives it). At control step t (1-based) the events of step t are applied first
(``weight``: one bit of a weight or bias word flipped, kept), then the forward pass, per layer l::

    h_l = W_l h_{l-1} + b_l,  ReLU'd unless last;   h_{-1} = obs with its lost entries zeroed
    then h_l's dead neurons = 0, stuck = value, lost entries (``drop`` at t) = 0, flipped words (``act``) flipped

and the action is clip(h_L, -1, 1), a non-finite entry commanding 0 (a NaN has no sign to clip to).
"""

from __future__ import annotations

import numpy as np

from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.controller import Controller
from neuroflyer.netx import faults as F


def actor_layers(policy_path=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """The actor's ``(W, b)`` per Linear layer as float32 arrays (None: the shipped policy)."""
    import torch

    from neuroflyer.models.actor import load_actor

    actor = load_actor(policy_path)
    return [
        (m.weight.detach().numpy().astype(np.float32), m.bias.detach().numpy().astype(np.float32))
        for m in actor
        if isinstance(m, torch.nn.Linear)
    ]


class AnnFaultController(Controller):
    """B robots flying the float32 actor, each under its own schedule drawn from ``(fault_seed, seed)``."""

    def __init__(
        self,
        layers: list[tuple[np.ndarray, np.ndarray]],
        seeds: list[int],
        specs: list[F.FaultSpec],
        fault_seed: int = 0,
        episode_length: int | None = None,
    ) -> None:
        self.layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in layers]
        self.sizes = [(w.shape[1], w.shape[0]) for w, _ in self.layers]
        self.seeds, self.specs, self.fault_seed = [int(s) for s in seeds], list(specs), int(fault_seed)
        cfg = EnvConfig()
        self.episode_length = int(episode_length or cfg.episode_length)
        self.episode_s = self.episode_length * cfg.control_dt

    def schedule_of(self, seed: int) -> F.Schedule:
        """The fault schedule of the episode of ``seed``."""
        return F.ann_schedule(
            self.specs, self.sizes, self.fault_seed, seed, self.episode_length, self.episode_s
        )

    def reset(self) -> None:
        self._w = [[(w.copy(), b.copy()) for w, b in self.layers] for _ in self.seeds]
        self._events = [self.schedule_of(s).events for s in self.seeds]
        self._masks = [self._neuron_masks(ev) for ev in self._events]
        self._t = 0

    def _neuron_masks(self, ev: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per layer, (dead or stuck, the value it is held at); NaN where the neuron is healthy."""
        held = [np.full(n_out, np.nan, np.float32) for _, n_out in self.sizes]
        for e in ev[(ev["kind"] == F.DEAD) | (ev["kind"] == F.STUCK)]:
            held[int(e["layer"])][int(e["index"])] = e["value"]
        return held

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self._t += 1
        t = self._t
        out = np.zeros((len(self.seeds), self.sizes[-1][1]))
        for r in range(len(self.seeds)):
            ev = self._events[r]
            now = ev[ev["step"] == t]
            for e in now[now["kind"] == F.WEIGHT]:
                w, b = self._w[r][int(e["layer"])]
                i = int(e["index"])
                flat = w.reshape(-1)
                if i < flat.size:
                    flat[i] = F.flip_float32(flat[i], int(e["bit"]))
                else:
                    b[i - flat.size] = F.flip_float32(b[i - flat.size], int(e["bit"]))
            out[r] = self._forward(r, obs[r], now)
        return np.clip(np.nan_to_num(out, nan=0.0, posinf=1.0, neginf=-1.0), -1.0, 1.0)

    def _forward(self, r: int, obs: np.ndarray, now: np.ndarray) -> np.ndarray:
        drops = now[now["kind"] == F.DROP]
        flips = now[now["kind"] == F.ACT]
        h = np.asarray(obs, np.float32).copy()
        h[drops["index"][drops["layer"] == F.INPUT_LINK]] = 0.0
        last = len(self.sizes) - 1
        with np.errstate(all="ignore"):  # an exponent flip may overflow: that is the fault
            for i, (w, b) in enumerate(self._w[r]):
                h = w @ h + b
                if i < last:
                    h = np.maximum(h, 0.0)
                held = self._masks[r][i]
                h = np.where(np.isnan(held), h, held).astype(np.float32)
                h[drops["index"][drops["layer"] == i]] = 0.0
                for e in flips[flips["layer"] == i]:
                    h[int(e["index"])] = F.flip_float32(h[int(e["index"])], int(e["bit"]))
        return h.astype(np.float64)
