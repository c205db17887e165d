"""An episode's per-inference figures from its timing and counts: operation counts, energy, throughput, EDP.

One inference is one action: K Lava steps for an SDNN, one forward pass for the ANN. Measured energy (a meter's)
is kept as it is; otherwise the operation-count model of ``neuroflyer.netx.energy_model`` gives it, labelled as
an estimate.
"""

from __future__ import annotations

from neuroflyer.netx import energy_model
from neuroflyer.processes.backends import SDNN_BACKENDS


def counts_per_inference(backend: str, activity: dict, k: int) -> dict:
    """Operation counts per inference (one action: K Lava steps for an SDNN) and per Lava step."""
    out = {key: None for key in COUNT_KEYS}
    if backend in SDNN_BACKENDS and activity:
        for name in ("synops", "messages", "neuron_updates"):
            per_step = activity[f"{name}_per_lava_step"]
            out[f"{name}_per_lava_step"] = per_step
            out[f"{name}_per_inference"] = k * per_step
        out["dense_macs_per_inference"] = activity["dense_macs_per_inference"]
    elif backend == "torch" and activity:
        out["dense_macs_per_inference"] = activity["dense_macs_per_inference"]
    return out


COUNT_KEYS = (
    "synops_per_inference",
    "dense_macs_per_inference",
    "messages_per_inference",
    "neuron_updates_per_inference",
    "synops_per_lava_step",
    "messages_per_lava_step",
    "neuron_updates_per_lava_step",
)


def energy(backend: str, perf: dict, activity: dict, k: int) -> dict:
    """The measured energy already in ``perf``, else the op-count estimate (SDNN or ANN), else none (PD)."""
    if str(perf.get("energy_source", "")).startswith("measured:"):
        return {}
    if backend in SDNN_BACKENDS and activity:
        return energy_model.sdnn_estimate(
            activity["synops_per_lava_step"],
            activity["messages_per_lava_step"],
            activity["neuron_updates_per_lava_step"],
            k,
        )
    if backend == "torch" and activity:
        return energy_model.ann_estimate(
            activity["dense_macs_per_inference"], activity["weights_per_inference"]
        )
    return {
        "energy_source": "none",
        "energy_j_per_inference": None,
        "dynamic_energy_j_per_inference": None,
        "static_energy_j_per_inference": None,
    }


def throughput_and_edp(perf: dict, k: int | None) -> dict:
    """Throughput (inverse latency, one robot), EDP, and the paper's SDNN conventions beside ours."""
    latency = perf.get("latency_ms_per_inference")
    e = perf.get("energy_j_per_inference")
    out = {
        "throughput_inferences_per_s": 1e3 / latency if latency else None,
        "edp_mjs_per_inference": 1e3 * e * latency * 1e-3 if (e is not None and latency) else None,
        "latency_ms_paper_2x_step": None,
        "throughput_paper_steps_per_s": None,
    }
    step = perf.get("ms_per_lava_step")
    if k is not None and step:
        # The paper: latency = 2 x time per step ("2 hidden layers"), throughput = steps per second.
        out["latency_ms_paper_2x_step"] = 2 * step
        out["throughput_paper_steps_per_s"] = 1e3 / step
    return out
