"""The operation-count energy model, the one home of every energy coefficient: its source and the estimates.

Every figure here is an **estimate** computed from counted operations, never a measurement: no power meter
enters this model. Where a meter exists (``neuroflyer.apps.report.meters``, a Loihi 2 board's profilers) its
measurement is kept instead; every figure this model gives is labelled ``estimate:<model>`` in results.json and
the tables. There is no public per-operation energy table for Loihi 2, so the SDNN estimate uses Loihi 1's
published figures, with Intel's measured Loihi 2 static power per chip and Intel's own step-time model for how
long that static power is drawn. The ANN estimate uses 45 nm arithmetic and SRAM figures. Both count only the
network's own operations: the paper's measured "dynamic" 8 mJ per inference on Loihi 2 is orders of magnitude
above the op-count figure (host I/O and board activity, not neural compute), so the two kinds of figure must
never be compared as if they were the same thing.

Tags on sources: [src] read in the cited source, [mem] a widely cited figure not re-read at the source,
[derived] arithmetic on sourced numbers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

PJ = 1e-12


@dataclass(frozen=True)
class NeurocoreCoefficients:
    """Per-operation energies of a neuromorphic core and the static power it draws while a step lasts."""

    name: str
    """Label written into ``energy_source`` as ``estimate:<name>``."""
    synop_j: float
    """One synaptic operation (a nonzero message times one fan-out weight), J."""
    neuron_active_j: float
    """Updating a neuron that sends a message this step, J."""
    neuron_idle_j: float
    """Updating a neuron that sends nothing this step, J."""
    message_j: float
    """Routing one graded-spike message to its destination core, J."""
    static_w_per_chip: float
    """Static (leakage) power of one chip, W."""
    synop_s: float
    """Core time per synaptic operation (Intel's step-time model), s."""
    neuron_s: float
    """Core time per neuron update, s."""
    barrier_s: float
    """Time-step barrier synchronisation, the floor of a step's duration, s."""
    sources: tuple[str, ...]
    """Where each figure comes from."""

    def step_time_s(self, synops: float, neuron_updates: float) -> float:
        """Chip time of one Lava step by Intel's model: the slowest of synapses, neurons and the barrier.

        The whole network is counted as if on one core, an upper bound for the first two terms; for this
        12-64-64-6 network the 10 us barrier dominates either way (5,248 x 0.66 ns = 3.5 us at full activity).
        """
        return max(self.synop_s * synops, self.neuron_s * neuron_updates, self.barrier_s)


LOIHI_OPCOUNT = NeurocoreCoefficients(
    name="loihi-opcount",
    synop_j=23.6 * PJ,
    neuron_active_j=81.0 * PJ,
    neuron_idle_j=52.0 * PJ,
    message_j=1.7 * PJ,
    static_w_per_chip=0.25,
    synop_s=0.66e-9,
    neuron_s=4e-9,
    barrier_s=10e-6,
    sources=(
        "synop 23.6 pJ, neuron update 81 pJ active / 52 pJ inactive, within-tile spike 1.7 pJ: Loihi 1, "
        "Davies et al., IEEE Micro 38(1) 2018, Table 1 [mem] (no Loihi 2 per-op table is public)",
        "static 0.25 W per chip: middle of 0.232-0.282 W measured on Oheo Gulch Loihi 2 boards, lava-dl "
        "tutorials/lava/lib/dl/netx/pilotnet_{sdnn,snn}/benchmark.ipynb stored outputs (2023-01) [src]",
        "0.66 ns per synop, 4 ns per neuron op, 10 us barrier: Intel's Loihi 2 step-time model in "
        "mbrehove/lava-dl tutorials/lava/lib/dl/netx/yolo_kp/benchmark_unthrottled.py [src]",
    ),
)
"""The SDNN model: Loihi 1's per-op energies, Loihi 2's static power and step-time model."""

LOIHI2_ALLIN_PJ_PER_SYNOP = 22.0
"""Cross-check, pJ: all-in dynamic energy per synop on Loihi 2 (neuron updates and routing included), 4.605 mJ /
209.03 M synops per frame of Intel's YOLO-KP SDNN run (mbrehove/lava-dl ``yolo_kp/benchmark_unthrottled
(1).ipynb`` outputs) [derived]."""
LOIHI2_ALLIN_SYNOP_J = LOIHI2_ALLIN_PJ_PER_SYNOP * PJ
"""The same, J."""


def allin_dynamic_energy_nj(synops: float) -> float:
    """Estimated dynamic energy of ``synops`` synaptic operations at the all-in figure, nJ."""
    return synops * LOIHI2_ALLIN_PJ_PER_SYNOP / 1000


@dataclass(frozen=True)
class MacCoefficients:
    """Per-operation energies of a float ANN on a conventional processor."""

    name: str
    """Label written into ``energy_source`` as ``estimate:<name>``."""
    mac_j: float
    """One fp32 multiply-accumulate (multiply + add), J."""
    weight_read_j: float
    """Reading one 32-bit weight or bias from on-chip SRAM, J."""
    sources: tuple[str, ...]
    """Where each figure comes from."""


ANN_45NM = MacCoefficients(
    name="ann-45nm",
    mac_j=(3.7 + 0.9) * PJ,
    weight_read_j=5.0 * PJ,
    sources=(
        "fp32 multiply 3.7 pJ + add 0.9 pJ; 8 kB cache 64-bit access 10 pJ (5 pJ per 32-bit weight): Horowitz, "
        "ISSCC 2014, 45 nm 0.9 V, as reproduced at https://pmc.ncbi.nlm.nih.gov/articles/PMC8934428/table/T3/ "
        "[src]",
        "no static part: no sourced figure for a CPU's or GPU's share of static power per inference; the "
        "paper's GPU figures (0.217 J total, 0.069 J dynamic) are measured board power, not this model",
    ),
)
"""The ANN model: 45 nm fp32 arithmetic and SRAM weight reads; static power is not modelled."""


def sdnn_estimate(
    synops_per_step: float,
    messages_per_step: float,
    neuron_updates_per_step: float,
    steps_per_inference: int,
    coeffs: NeurocoreCoefficients = LOIHI_OPCOUNT,
) -> dict:
    """Energy of one inference (``steps_per_inference`` Lava steps) of an SDNN from its counted operations.

    Per Lava step: dynamic = synops x e_synop + messages x e_message + active neurons x e_active + the other
    updates x e_idle (a neuron that sends a message is the active one); static = P_static x the modelled chip
    step time. Per inference: K times each. Returns joules; ``energy_source`` names the model.
    """
    active = min(messages_per_step, neuron_updates_per_step)
    dynamic_step = (
        synops_per_step * coeffs.synop_j
        + messages_per_step * coeffs.message_j
        + active * coeffs.neuron_active_j
        + (neuron_updates_per_step - active) * coeffs.neuron_idle_j
    )
    step_s = coeffs.step_time_s(synops_per_step, neuron_updates_per_step)
    static_step = coeffs.static_w_per_chip * step_s
    k = int(steps_per_inference)
    return {
        "energy_source": f"estimate:{coeffs.name}",
        "dynamic_energy_j_per_inference": k * dynamic_step,
        "static_energy_j_per_inference": k * static_step,
        "energy_j_per_inference": k * (dynamic_step + static_step),
        "modelled_chip_ms_per_lava_step": 1e3 * step_s,
        "dynamic_energy_j_per_inference_allin22pj": k * synops_per_step * LOIHI2_ALLIN_SYNOP_J,
    }


def ann_estimate(macs: float, weights: float, coeffs: MacCoefficients = ANN_45NM) -> dict:
    """Dynamic energy of one dense ANN inference from its MACs and weight reads; static is not modelled (None)."""
    dynamic = macs * coeffs.mac_j + weights * coeffs.weight_read_j
    return {
        "energy_source": f"estimate:{coeffs.name}",
        "dynamic_energy_j_per_inference": dynamic,
        "static_energy_j_per_inference": None,
        "energy_j_per_inference": None,
    }


def model_card() -> dict:
    """Every coefficient and source, for results.json (so a reader can redo the arithmetic)."""
    return {
        LOIHI_OPCOUNT.name: asdict(LOIHI_OPCOUNT),
        ANN_45NM.name: asdict(ANN_45NM),
        "loihi2_allin_synop_j": LOIHI2_ALLIN_SYNOP_J,
    }
