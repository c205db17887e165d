"""Episode records -> one result per (backend, task, condition): every metric as mean, SD and median.

Only complete episodes count; episodes cut short (an interrupted run, a diverged simulation) are counted in
``partial_episodes`` and listed, so a report written after a stop says what is missing.
"""

from __future__ import annotations

from neuroflyer.apps.report.metrics import POSE_KEYS, settling_values, stats
from neuroflyer.apps.report.perf import COUNT_KEYS

PERF_KEYS = (
    "latency_ms_per_inference",
    "throughput_inferences_per_s",
    "ms_per_lava_step",
    "latency_ms_paper_2x_step",
    "throughput_paper_steps_per_s",
    "energy_j_per_inference",
    "dynamic_energy_j_per_inference",
    "static_energy_j_per_inference",
    "edp_mjs_per_inference",
    *COUNT_KEYS,
    "modelled_chip_ms_per_lava_step",
    "dynamic_energy_j_per_inference_allin22pj",
)
"""Per-inference figures of results.json (one inference is one action: K Lava steps for an SDNN)."""

RESULT_KEYS = (*POSE_KEYS, "success_rate", "settling_time_s", *PERF_KEYS, "energy_source")
"""Every metric key a result carries (a metric a backend does not have is null)."""


def group_key(record: dict) -> tuple[str, str, str]:
    return record["backend"], record["task"], record.get("label", "")


def aggregate(records: list[dict]) -> list[dict]:
    """One result per (backend, task, label), in the order the groups first appear in ``records``."""
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        groups.setdefault(group_key(record), []).append(record)
    return [_result(key, rs) for key, rs in groups.items()]


def _result(key: tuple[str, str, str], records: list[dict]) -> dict:
    done = sorted((r for r in records if r["complete"]), key=lambda r: r["seed"])
    partial = sorted(r["seed"] for r in records if not r["complete"])
    out: dict = {
        "backend": key[0],
        "task": key[1],
        "label": key[2],
        "num_episodes": len(done),
        "partial_episodes": len(partial),
        "partial_seeds": partial,
        "seeds": [r["seed"] for r in done],
        "env": done[0]["env"] if done else (records[0]["env"] if records else {}),
    }
    for name in POSE_KEYS:
        out[name] = stats([r["summary"].get(name) for r in done])
    out["success_rate"] = stats([float(r["summary"]["success"]) for r in done])
    episode_s = out["env"].get("episode_length", 0) * out["env"].get("control_dt", 0.0)
    settling, not_settled = settling_values([r["summary"].get("settling_time_s") for r in done], episode_s)
    out["settling_time_s"] = stats(settling)
    out["not_settled"] = not_settled
    for name in PERF_KEYS:
        out[name] = stats([r["perf"].get(name) for r in done])
    sources = sorted({str(r["perf"].get("energy_source", "none")) for r in done})
    out["energy_source"] = "; ".join(sources) if sources else "none"
    out["timing_source"] = "; ".join(sorted({r["perf"].get("timing_source", "none") for r in done}))
    replay = [
        r["activity"].get("replay_actions_match") for r in done if "replay_actions_match" in r["activity"]
    ]
    out["activity_replay_matches"] = f"{sum(map(bool, replay))}/{len(replay)}" if replay else None
    models = {r["activity"].get("sigma_delta_model") for r in done} - {None}
    out["sigma_delta_model"] = ", ".join(sorted(models)) if models else None
    out["episodes"] = [{"seed": r["seed"], **r["summary"], **_perf_summary(r["perf"])} for r in done]
    return out


def _perf_summary(perf: dict) -> dict:
    return {
        k: perf.get(k) for k in ("latency_ms_per_inference", "energy_j_per_inference", "synops_per_inference")
    }
