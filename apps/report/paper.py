"""The paper's Tables I and II (Stewart et al., arXiv:2512.03911).

Mean and SD over 10 seeds. Pose errors are "averaged across all axes of motion"; GPU energy is Zeus's
measurement on a Quadro RTX 8000, Loihi 2's the board profiler's on a Kapoho Point N3C1 (8 chips, the network
on one; the research notes find its static share consistent with no idle-chip subtraction). Loihi latency is
2 x the measured time per step. The undock rows have SD 0 in the paper (one deterministic goal).
"""

from __future__ import annotations

PAPER = "Stewart et al. 2025 (arXiv:2512.03911)"

TABLE1 = {
    # (platform, task): (rmse_pos_m, final_pos_m, rmse_ori_deg, final_ori_deg), each (mean, sd)
    ("GPU ANN", "random"): ((0.142, 0.048), (0.060, 0.059), (15.468, 3.721), (0.581, 0.397)),
    ("Loihi 2 SDNN", "random"): ((0.225, 0.047), (0.402, 0.092), (18.198, 4.882), (9.136, 2.852)),
    ("GPU ANN", "undock"): ((0.118, 0.0), (0.021, 0.0), (0.829, 0.0), (0.171, 0.0)),
    ("Loihi 2 SDNN", "undock"): ((0.143, 0.0), (0.202, 0.0), (4.399, 0.0), (5.152, 0.0)),
}
"""Table I: RMSE position [m], final position [m], RMSE orientation [deg], final orientation [deg]."""

TABLE2 = {
    # (platform, task): (total J/inf, dynamic J/inf, latency ms, throughput inf/s, EDP mJ s), each (mean, sd)
    ("GPU ANN", "random"): ((0.217, 0.041), (0.069, 0.041), (4.944, 0.062), (202.283, 2.546), (1.074, 0.203)),
    ("Loihi 2 SDNN", "random"): (
        (0.013, 0.001),
        (0.008, 0.001),
        (4.257, 0.277),
        (471.675, 32.492),
        (0.056, 0.007),
    ),
    ("GPU ANN", "undock"): ((0.216, 0.029), (0.065, 0.027), (5.034, 0.103), (198.725, 4.052), (1.090, 0.166)),
    ("Loihi 2 SDNN", "undock"): (
        (0.013, 0.001),
        (0.008, 0.001),
        (4.197, 0.328),
        (479.149, 36.602),
        (0.054, 0.008),
    ),
}
"""Table II: total and dynamic energy per inference [J], latency [ms], throughput [inf/s], EDP [mJ s]."""

ENERGY_SOURCE = {"GPU ANN": "measured:zeus (paper)", "Loihi 2 SDNN": "measured:loihi2power (paper)"}
