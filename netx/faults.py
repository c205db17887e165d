"""Seeded fault models of the SDNN's hardware and of the ANN, as a schedule computed before an episode flies.

The model. One episode of the SDNN is ``num_steps`` Lava steps t = 1..T (its pre-roll included); the faults of
a kind are drawn with ``numpy.random.default_rng([seed, episode])`` (``seed`` names the sweep, ``episode`` is
the episode's goal seed), so the emulator and the Lava graph apply the same list. Each event is one row
``(step, kind, layer, index, bit, value)``: applied before step ``step`` computes (a message mask: during it).
``layer`` indexes the network the SDNN process holds (``netx.network.load_network(path, first_layer)``);
``index`` is a neuron, or a weight's flat index ``row * n_in + col``; layer ``-1`` is the host's input link.

========== =========================================== ============================================ ==========
kind       what changes                                 where                                        how long
========== =========================================== ============================================ ==========
weight     one bit b of one 8-bit weight word           every Dense; m = w >> u (u = 1 - weight_exp:  permanent
           (two's complement, then w = m << u)          slayer's even x64 integer halved, [-128,127])
threshold  one bit of one neuron's 24-bit vth           SigmaDelta neurons                            permanent
state      one bit of one 24-bit word, act or sigma,    every act (SigmaDelta) and sigma              transient
           each word equally likely                     (SigmaDelta and the output Sigma)
sigma, act one bit of that word alone                   as ``state``                                  transient
drop       one graded spike lost on its way             every sender (host input link, SigmaDelta)    that step
dead       the neuron sends nothing                     SigmaDelta neurons                            permanent
stuck      the neuron's activation is held at ``value``  SigmaDelta neurons                            permanent
core       a block of ``rate`` consecutive neurons of   one SigmaDelta layer                          permanent
           one layer dead (a lost neurocore)
rewrite    weights and thresholds written from the file  the host (the weight scrub)                  -
========== =========================================== ============================================ ==========

A 24-bit flip is ``w ^ (1 << b)`` on the state's 24-bit two's complement word, sign-extended back. ``stuck``
holds what the layer below receives, ``max(sigma + bias, 0)``, at ``value`` (float activation): the neuron sends
the step to it once and then nothing. (A register stuck sending one nonzero message every Lava step would be a
ramp in every integrator downstream.) Bit flips arrive at uniform random steps of the episode; dead, stuck and
core faults are there from step 1.

Rates (``FaultSpec.rate``): bit flips as a count per episode, or (``per_bit_hour``) per bit per hour of flight,
so the count is Poisson with mean ``rate * bits * episode_s / 3600`` (bits: the words of the kind times their
width); ``drop`` as the probability that each message (each sender, each Lava step) is lost, so the fraction
dropped is ``rate`` in expectation; ``dead`` and ``stuck`` as the fraction of the SigmaDelta neurons (rounded);
``core`` as the block's size in neurons.

The ANN (``ann_schedule``): the same kinds on the float32 actor, one step a control step (one forward pass):
``weight`` flips one of 32 bits (exponent and sign included) of a weight or bias, permanently; ``state`` one bit
of one hidden or output activation during that forward pass; ``drop`` zeroes an activation with probability
``rate`` per pass; ``dead``, ``stuck`` and ``core`` as above. There are no thresholds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.network import DELTA, SIGMA, SIGMA_DELTA, NetxNetwork

KINDS = ("weight", "threshold", "state", "sigma", "act", "drop", "dead", "stuck", "core", "rewrite")
"""Event kinds, in code order (``EVENT_DTYPE``'s ``kind`` is the index)."""
SPEC_KINDS = KINDS[:-1]
"""What a ``FaultSpec`` may ask for (``rewrite`` is the host's, added by a mitigation)."""
BIT_FLIPS = ("weight", "threshold", "state", "sigma", "act")
"""Kinds whose rate is a number of flipped bits."""
WEIGHT_BITS = 8
"""Width of a weight word."""
FLOAT_BITS = 32
"""Width of the ANN's float32 words."""
WEIGHT, THRESHOLD, STATE, SIGMA_KIND, ACT, DROP, DEAD, STUCK, CORE, REWRITE = range(len(KINDS))
INPUT_LINK = -1
"""``layer`` of the host's input messages into the first Dense."""

EVENT_DTYPE = np.dtype(
    [
        ("step", np.int64),
        ("kind", np.int8),
        ("layer", np.int16),
        ("index", np.int64),
        ("bit", np.int8),
        ("value", np.float64),
    ]
)
"""One fault event (``kind`` indexes ``KINDS``; ``state`` events are written as ``sigma`` or ``act``)."""


@dataclass(frozen=True)
class FaultSpec:
    """One kind of fault at one rate (units in the module docstring)."""

    kind: str
    """One of ``SPEC_KINDS``."""
    rate: float
    """Flips per episode (or per bit per hour), a message-loss probability, a neuron fraction or a core size."""
    per_bit_hour: bool = False
    """Bit flips only: ``rate`` is per bit per hour of flight (a Poisson count) rather than per episode."""
    value: float = 1.0
    """``stuck``: the activation the neuron is held at (float units)."""

    def __post_init__(self) -> None:
        if self.kind not in SPEC_KINDS:
            raise NetxError(f"unknown fault kind {self.kind!r}; choose one of {', '.join(SPEC_KINDS)}")
        if not np.isfinite(self.rate) or self.rate < 0:
            raise NetxError(f"fault rate {self.rate!r} must be a finite number >= 0")
        if self.kind in ("drop", "dead", "stuck") and self.rate > 1:
            raise NetxError(f"{self.kind}: rate {self.rate} is a fraction, at most 1")
        if self.per_bit_hour and self.kind not in BIT_FLIPS:
            raise NetxError(f"{self.kind}: only bit flips have a rate per bit per hour")


@dataclass
class Schedule:
    """An episode's fault events, sorted by step."""

    events: np.ndarray
    """``EVENT_DTYPE`` rows."""
    num_steps: int
    """Steps of the episode the draw covered (Lava steps; control steps for the ANN)."""

    def kind(self, name: str) -> np.ndarray:
        """The events of one kind."""
        return self.events[self.events["kind"] == KINDS.index(name)]

    def with_events(self, extra: np.ndarray) -> Schedule:
        """A copy with ``extra`` events merged in (stable order within a step: these come last)."""
        events = np.concatenate([self.events, np.asarray(extra, EVENT_DTYPE)])
        return Schedule(events[np.argsort(events["step"], kind="stable")], self.num_steps)


def events(step, kind, layer, index, bit=0, value=0.0) -> np.ndarray:
    """Events from equal-length arrays (or scalars)."""
    step = np.atleast_1d(np.asarray(step, np.int64))
    out = np.zeros(step.size, EVENT_DTYPE)
    out["step"], out["kind"], out["layer"], out["index"] = step, kind, layer, index
    out["bit"], out["value"] = bit, value
    return out


def rewrite_events(steps) -> np.ndarray:
    """The weight scrub's host writes before each of ``steps``."""
    return events(np.asarray(steps, np.int64), REWRITE, 0, 0)


# ------------------------------------------------------------------------------------------------ the words
def flip_int(value: int | np.ndarray, bit: int, width: int) -> np.ndarray:
    """Flip ``bit`` of ``value``'s ``width``-bit two's complement word and sign-extend it back (int64)."""
    mask = (1 << width) - 1
    word = (np.asarray(value, np.int64) & mask) ^ (1 << int(bit))
    return np.where(word >= 1 << (width - 1), word - (1 << width), word)


def flip_float32(value: np.ndarray, bit: int) -> np.ndarray:
    """Flip ``bit`` (0: mantissa LSB, 23-30: exponent, 31: sign) of float32 values."""
    raw = np.asarray(value, np.float32).copy().view(np.uint32)
    raw ^= np.uint32(1 << int(bit))
    return raw.view(np.float32)


def weight_shift(layer) -> int:
    """u with weight = m << u and m the layer's 8-bit word (``NetxError`` where the weights do not fit one)."""
    u = max(1 - int(layer.weight_exp), 0)
    w = np.asarray(layer.weight, np.int64)
    m = w >> u
    if (m << u != w).any() or m.min() < -(1 << 7) or m.max() >= 1 << 7:
        raise NetxError("weight flips need slayer's 8-bit weights (even x64 integers in [-256, 254])")
    return u


def flip_weight(weight: int, bit: int, shift: int) -> int:
    """A Lava weight ``m << shift`` with bit ``bit`` of its 8-bit word m flipped."""
    return int(flip_int(int(weight) >> shift, bit, WEIGHT_BITS)) << shift


# ------------------------------------------------------------------------------------------------ the SDNN
@dataclass(frozen=True)
class _Words:
    """Where each kind's words are in a network: (layer, count) blocks."""

    weights: list
    thresholds: list
    sigma: list
    act: list
    senders: list
    hidden: list


def _words(net: NetxNetwork) -> _Words:
    weights, thresholds, sigma, act, senders, hidden = [], [], [], [], [], []
    if net.layers[0].neuron != DELTA:
        senders.append((INPUT_LINK, net.layers[0].n_in))
    for i, layer in enumerate(net.layers):
        if layer.neuron != DELTA:
            weights.append((i, layer.weight.size))
            sigma.append((i, layer.n_out))
        if layer.neuron != SIGMA:
            senders.append((i, layer.n_out))
        if layer.neuron == SIGMA_DELTA:
            thresholds.append((i, layer.n_out))
            act.append((i, layer.n_out))
            hidden.append((i, layer.n_out))
    return _Words(weights, thresholds, sigma, act, senders, hidden)


def _pick(rng, blocks: list, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n draws, uniform over the words of ``blocks`` ((layer, count, kind) triples): the block and the index."""
    sizes = np.array([b[1] for b in blocks], np.int64)
    flat = rng.integers(0, sizes.sum(), n) if n else np.zeros(0, np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    which = np.searchsorted(starts, flat, side="right") - 1
    return which, flat - starts[which]


def _flip_count(rng, spec: FaultSpec, bits: int, episode_s: float) -> int:
    if spec.per_bit_hour:
        return int(rng.poisson(spec.rate * bits * episode_s / 3600.0))
    return int(round(spec.rate))


def flip_blocks(net: NetxNetwork, kind: str) -> tuple[list, int]:
    """The (layer, words, event kind) blocks a bit flip of ``kind`` is drawn over, and the word width."""
    w = _words(net)
    tag = lambda blocks, code: [(layer, count, code) for layer, count in blocks]  # noqa: E731
    return {
        "weight": (tag(w.weights, WEIGHT), WEIGHT_BITS),
        "threshold": (tag(w.thresholds, THRESHOLD), fp.STATE_BITS),
        "sigma": (tag(w.sigma, SIGMA_KIND), fp.STATE_BITS),
        "act": (tag(w.act, ACT), fp.STATE_BITS),
        "state": (tag(w.act, ACT) + tag(w.sigma, SIGMA_KIND), fp.STATE_BITS),
    }[kind]


def schedule(
    specs: list[FaultSpec], net: NetxNetwork, seed: int, episode: int, num_steps: int, episode_s: float
) -> Schedule:
    """The SDNN's fault events of one episode of ``num_steps`` Lava steps (``episode_s`` seconds of flight)."""
    rng = np.random.default_rng([int(seed), int(episode)])
    words = _words(net)
    out = []
    for spec in specs:
        kind = spec.kind
        if kind in BIT_FLIPS:
            blocks, width = flip_blocks(net, kind)
            n = _flip_count(rng, spec, width * sum(b[1] for b in blocks), episode_s)
            which, index = _pick(rng, blocks, n)
            layer = np.array([b[0] for b in blocks], np.int64)[which]
            code = np.array([b[2] for b in blocks], np.int64)[which]
            steps = rng.integers(1, num_steps + 1, n)
            out.append(events(steps, code, layer, index, rng.integers(0, width, n)))
        elif kind == "drop":
            out += _drop_events(rng, spec, words.senders, num_steps)
        else:
            out.append(_neuron_events(rng, spec, words.hidden))
    return _sorted(out, num_steps)


def _drop_events(rng, spec: FaultSpec, senders: list, num_steps: int) -> list:
    """Each sender's message lost with probability ``rate`` at each step."""
    out = []
    for layer, count in senders:
        step, index = np.nonzero(rng.random((num_steps, count)) < spec.rate)
        out.append(events(step + 1, DROP, layer, index))
    return out


def _neuron_events(rng, spec: FaultSpec, hidden: list) -> np.ndarray:
    """``dead`` / ``stuck``: a fraction of the hidden neurons; ``core``: a block of one hidden layer; from step 1."""
    if spec.kind == "core":
        layer, count = hidden[int(rng.integers(len(hidden)))]
        size = min(int(round(spec.rate)), count)
        start = int(rng.integers(0, count - size + 1))
        return events(np.ones(size), DEAD, layer, np.arange(start, start + size))
    total = sum(c for _, c in hidden)
    flat = np.sort(rng.choice(total, int(round(spec.rate * total)), replace=False))
    starts = np.cumsum([0] + [c for _, c in hidden])
    which = np.searchsorted(starts, flat, side="right") - 1
    layer = np.array([ly for ly, _ in hidden], np.int64)[which]
    code, value = (DEAD, 0.0) if spec.kind == "dead" else (STUCK, spec.value)
    return events(np.ones(flat.size), code, layer, flat - starts[which], 0, value)


def _sorted(parts: list, num_steps: int) -> Schedule:
    all_events = np.concatenate(parts) if parts else np.zeros(0, EVENT_DTYPE)
    return Schedule(all_events[np.argsort(all_events["step"], kind="stable")], int(num_steps))


# ------------------------------------------------------------------------------------------------ the ANN
def ann_schedule(
    specs: list[FaultSpec],
    sizes: list[tuple[int, int]],
    seed: int,
    episode: int,
    num_steps: int,
    episode_s: float,
) -> Schedule:
    """The float32 actor's fault events of one episode of ``num_steps`` control steps (one forward pass each).

    ``sizes`` are the Linear layers' ``(n_in, n_out)``; layer l's weight words are its ``n_out * n_in`` weights
    (row-major) then its ``n_out`` biases; its activations are its outputs (ReLU'd except the last), layer -1
    the observation. Thresholds do not exist here, so a ``threshold`` spec yields no event.
    """
    rng = np.random.default_rng([int(seed), int(episode)])
    n_layers = len(sizes)
    weight_blocks = [(i, n_out * n_in + n_out, WEIGHT) for i, (n_in, n_out) in enumerate(sizes)]
    act_blocks = [(i, n_out, ACT) for i, (_, n_out) in enumerate(sizes)]
    senders = [(INPUT_LINK, sizes[0][0])] + [(i, sizes[i][1]) for i in range(n_layers - 1)]
    hidden = [(i, sizes[i][1]) for i in range(n_layers - 1)]
    out = []
    for spec in specs:
        kind = spec.kind
        if kind == "threshold":
            continue
        if kind in BIT_FLIPS:
            blocks = weight_blocks if kind == "weight" else act_blocks
            n = _flip_count(rng, spec, FLOAT_BITS * sum(b[1] for b in blocks), episode_s)
            which, index = _pick(rng, blocks, n)
            layer = np.array([b[0] for b in blocks], np.int64)[which]
            code = WEIGHT if kind == "weight" else ACT
            steps = rng.integers(1, num_steps + 1, n)
            out.append(events(steps, code, layer, index, rng.integers(0, FLOAT_BITS, n)))
        elif kind == "drop":
            out += _drop_events(rng, spec, senders, num_steps)
        else:
            out.append(_neuron_events(rng, spec, hidden))
    return _sorted(out, num_steps)
