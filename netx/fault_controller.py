"""The SDNN under faults as a batched controller, with the host's optional mitigations.

Each robot flies its own ``FaultyEmulator`` (``neuroflyer.netx.emulator_faults``) on the chip's input path (the
host's Delta encoder, as ``EmulatorController`` and every Lava backend), its schedule drawn at ``reset`` from
``(fault_seed, episode seed)`` (``neuroflyer.netx.faults.schedule``). Per control step c = 0, 1, ... the host:

    state scrub (c > 0, c % N == 0): zero the SDNN's state and its own encoder's; this control step then
        runs the episode start's pre-roll (P more Lava steps, the ramp), so its action answers the whole
        observation, as the first one does
    weight scrub (c > 0, c % M == 0, M = round(weight_scrub_s / control_dt)): write weights and thresholds
        from the file before the step's first Lava step
    dead-neuron compensation (at ``reset``): each dead or stuck hidden neuron's mean share folded into the
        next layer's bias or the host's output (``neuroflyer.netx.fault_compensation``)
    output guard (c > 0): a = the step's action; if max |a - a_good| > max_change, send a_good (the last action
        that passed) instead, and after ``guard_reset_after`` such steps in a row scrub the state as above at the
        next control step, whose action is then taken as it is; else a_good = a

``max_change`` defaults to ``GUARD_MAX_CHANGE``: 1 - exp(-control_dt / tau) with Astrobee's nozzle-servo lag
tau (``neuroflyer.envs.actuation``), the farthest the delivered wrench moves in one control step towards a
command one full scale away; a larger step of the command is more than the thrusters follow in one step.

The schedule's steps are the flight's Lava steps, P + K c + k: a scrub's pre-roll runs outside that clock
(``FaultyEmulator.scrub``), so every variant meets the same faults at the same moments of the flight.

Costs, per robot since ``reset`` (``episode_counts``): Lava steps run (the scrubs' pre-rolls included),
synaptic operations (``FaultyEmulator.synops``), state scrubs, weight rewrites, held actions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from neuroflyer.envs.actuation import ASTROBEE_ACTUATOR_TAU_S
from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.controller import Controller
from neuroflyer.netx import faults as F
from neuroflyer.netx.emulator_faults import FaultyEmulator

CONTROL_DT_S = EnvConfig().control_dt
GUARD_MAX_CHANGE = 1.0 - math.exp(-CONTROL_DT_S / ASTROBEE_ACTUATOR_TAU_S)
"""The output guard's default bound on a step's action change, a fraction of the fan limits (0.76)."""


@dataclass(frozen=True)
class Mitigations:
    """The host's defences; each off by default."""

    state_scrub_steps: int = 0
    """N: reset the SDNN's state every N control steps, with the episode start's pre-roll; 0: never."""
    weight_scrub_s: float = 0.0
    """Rewrite the weights and thresholds from the file every this many seconds of flight; 0: never."""
    guard: bool = False
    """Hold an action whose change exceeds ``guard_max_change`` at the last good one."""
    guard_max_change: float = GUARD_MAX_CHANGE
    """The guard's bound on max |a - a_good| over the axes, a fraction of the fan limits."""
    guard_reset_after: int = 3
    """That many held actions in a row scrub the state at the next control step."""
    compensate_dead: bool = False
    """Replace each dead (or stuck) hidden neuron by its mean activation (``netx.fault_compensation``)."""

    def weight_scrub_steps(self, control_dt: float = CONTROL_DT_S) -> int:
        """M, control steps between weight rewrites (0: never)."""
        return max(int(round(self.weight_scrub_s / control_dt)), 1) if self.weight_scrub_s > 0 else 0

    @property
    def name(self) -> str:
        """A short label: ``none`` or the mitigations joined by ``+``."""
        parts = []
        if self.state_scrub_steps:
            parts.append(f"state scrub {self.state_scrub_steps}")
        if self.weight_scrub_s:
            parts.append(f"weight scrub {self.weight_scrub_s:g} s")
        if self.guard:
            parts.append("guard")
        if self.compensate_dead:
            parts.append("compensation")
        return " + ".join(parts) or "none"


class FaultController(Controller):
    """B robots, each with its own faulty SDNN; ``seeds`` are the episodes' seeds (one per robot)."""

    def __init__(
        self,
        net_path,
        seeds: list[int],
        specs: list[F.FaultSpec],
        fault_seed: int = 0,
        mitigations: Mitigations | None = None,
        episode_length: int | None = None,
    ) -> None:
        from neuroflyer.netx.network import load_network
        from neuroflyer.netx.validate import load_astrobee_sdnn

        net_file, self.meta = load_astrobee_sdnn(net_path)
        self.host_vth = int(net_file.layers[0].vth)
        self.net = load_network(net_path, first_layer=1)  # the chip's graph: the host encodes
        self.codec = self.meta.codec
        self.seeds, self.specs, self.fault_seed = [int(s) for s in seeds], list(specs), int(fault_seed)
        self.mitigations = mitigations or Mitigations()
        self.episode_length = int(episode_length or EnvConfig().episode_length)
        self.robots = [FaultyEmulator(self.net, meta=self.meta) for _ in self.seeds]
        self.net_path = net_path

    def schedule_of(self, seed: int) -> F.Schedule:
        """The fault schedule of the episode of ``seed``."""
        steps = self.codec.clock.episode_steps(self.episode_length)
        return F.schedule(
            self.specs, self.net, self.fault_seed, seed, steps, self.episode_length * CONTROL_DT_S
        )

    def reset(self) -> None:
        b = len(self.robots)
        self._y_offset = np.zeros((b, self.net.n_out))
        means = None
        for r, (emu, seed) in enumerate(zip(self.robots, self.seeds, strict=True)):
            emu.start(self.schedule_of(seed))
            if self.mitigations.compensate_dead:
                from neuroflyer.netx.fault_compensation import compensation, mean_activations

                means = mean_activations(self.net_path) if means is None else means
                bias, self._y_offset[r] = compensation(emu, emu.schedule, means)
                emu.add_bias(bias)
        self._enc = [None] * b
        self._good = [None] * b
        self._held_run = np.zeros(b, np.int64)
        self._scrub_next = np.zeros(b, bool)
        self._c = 0
        self.scrubs = np.zeros(b, np.int64)
        self.rewrites = np.zeros(b, np.int64)
        self.held = np.zeros(b, np.int64)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        m, c = self.mitigations, self._c
        m_w = m.weight_scrub_steps()
        out = np.zeros((len(self.robots), self.net.n_out))
        for b, emu in enumerate(self.robots):
            periodic = bool(m.state_scrub_steps) and c > 0 and c % m.state_scrub_steps == 0
            if self._scrub_next[b]:
                self._good[b] = None  # the fresh network's first answer is the reference again
            if periodic or self._scrub_next[b]:
                emu.scrub()
                self._enc[b], self._scrub_next[b] = None, False
                self.scrubs[b] += 1
            if m_w and c > 0 and c % m_w == 0:
                emu.rewrite()
                self.rewrites[b] += 1
            out[b] = self._guarded(b, self._act(b, emu, obs[b : b + 1])[0])
        self._c += 1
        return out

    def _act(self, b: int, emu: FaultyEmulator, obs: np.ndarray) -> np.ndarray:
        """One control step through the host's Delta encoder (``EmulatorController``'s host path)."""
        for q in emu.control_inputs(obs):
            if self._enc[b] is None:
                self._enc[b] = (np.zeros(q.shape, np.int32), np.zeros(q.shape, np.int32))
            message, act, residue, _ = self.codec.delta_encode(q, *self._enc[b], self.host_vth)
            self._enc[b] = (act, residue)
            y = emu.step(message)
        return self.codec.decode(y + self._y_offset[b])

    def _guarded(self, b: int, a: np.ndarray) -> np.ndarray:
        m = self.mitigations
        if not m.guard:
            return a
        good = self._good[b]
        if good is not None and np.max(np.abs(a - good)) > m.guard_max_change:
            self.held[b] += 1
            self._held_run[b] += 1
            if self._held_run[b] >= m.guard_reset_after:
                self._scrub_next[b], self._held_run[b] = True, 0
            return good
        self._good[b], self._held_run[b] = a, 0
        return a

    def episode_counts(self) -> list[dict]:
        """Per robot: Lava steps, synaptic operations, state scrubs, weight rewrites, held actions."""
        return [
            {
                "lava_steps": int(emu.steps_run),
                "synops": int(emu.synops),
                "state_scrubs": int(self.scrubs[b]),
                "weight_rewrites": int(self.rewrites[b]),
                "held_actions": int(self.held[b]),
                "faults": int(emu.schedule.events.size) if emu.schedule is not None else 0,
            }
            for b, emu in enumerate(self.robots)
        ]
