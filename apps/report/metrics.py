"""Statistics over episodes: mean, SD and median of each metric, settling time, and the 95 % band of a series.

Conventions (the paper's): mean +- 1 SD over the episodes (seeds), the SD with Bessel's correction (ddof=1, as
pandas and most papers compute it; 0 for a single episode). The band of Figures 1-2 is the 95 % confidence
interval of the mean, mean +- t(0.975, n-1) * SD / sqrt(n).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def stats(values: Sequence[float | None]) -> dict | None:
    """``{"mean", "sd", "median", "n"}`` of the finite values, or None when there are none.

    None and NaN entries (a metric a backend does not have) are left out, and ``n`` says how many counted.
    """
    arr = np.array([v for v in values if v is not None], dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return None
    sd = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return {"mean": float(arr.mean()), "sd": sd, "median": float(np.median(arr)), "n": int(arr.size)}


def settling_values(settling: Sequence[float | None], episode_s: float) -> tuple[list[float], int]:
    """Settling times with an episode that never settled counted as the episode length, and how many did not."""
    not_settled = sum(1 for s in settling if s is None)
    return [episode_s if s is None else float(s) for s in settling], not_settled


def band95(series: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 95 % confidence interval of the mean over axis 0 of (episodes, T); a single episode has no band."""
    from scipy.special import stdtrit  # Student's t quantile (scipy.stats takes seconds to import)

    x = np.asarray(series, dtype=np.float64)
    mean = x.mean(axis=0)
    n = x.shape[0]
    if n < 2:
        return mean, mean.copy(), mean.copy()
    half = stdtrit(n - 1, 0.975) * x.std(axis=0, ddof=1) / np.sqrt(n)
    return mean, mean - half, mean + half


POSE_KEYS = (
    "rmse_position_m",
    "final_position_m",
    "rmse_orientation_deg",
    "final_orientation_deg",
    "rmse_position_m_axis_mean",
    "final_position_m_axis_mean",
    "rmse_orientation_deg_axis_mean",
    "final_orientation_deg_axis_mean",
)
"""Pose metrics of results.json (``neuroflyer.envs.episode.Episode`` computes them): the Euclidean norms, then
the paper's convention (per-axis |error| or per-axis RMSE, averaged over x, y and z)."""
