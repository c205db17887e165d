"""The host's dither: a small offset on the observation's rotation entries whose sign flips every control step.

At the paper's hidden threshold a SigmaDelta neuron holds back every change smaller than its threshold. Near the
goal the observation changes by less than that, so the network's output stays where its last messages left it,
and the closed loop ends in a small limit cycle (0.5-0.9 mm/s, 0.1 deg/s at the end of an episode) whose snapshot
is the final error. A zero-mean offset of +-a that flips every control step keeps the neurons near their
thresholds sending, so on average the output follows the observation: the classical dither of a quantizer, paid
for in messages. The robot averages the alternating action away.

Only the rate and attitude-error entries are dithered: attitude is what the limit cycle leaves farthest from
the goal, and dithering the velocity and position entries as well paid synaptic operations for little. On goals
300000-300199 (the pre-rolled conversion at threshold 0.1): all twelve entries at +-0.0015, 0.079 cm / 0.091 deg
at 7.2 % of the dense MACs; the six rotation entries at +-0.0035, 0.065 cm / 0.080 deg at 9.5 %; those and the
translation entries at +-0.0004, 0.068 cm / 0.076 deg at 10.2 %.

The sign of each entry makes the dither of an axis's attitude error and of its rate push a PD-like policy's
torque (Kp e - Kd w) the same way, so a small amplitude suffices, and alternates over the x, y and z axes so it
pushes no axis in common.

Host-side arithmetic, applied by the host codec (``netx.host.HostCodec.encode``) before the saturation and the
ramp: the chip runs the network it always runs. The signs here are Astrobee's observation layout; a file
carries its own (``HostCodec.dither_signs``).
"""

from __future__ import annotations

import numpy as np

DITHER_AT_PAPER_THRESHOLD = 0.0035
"""The default amplitude at the paper's threshold, vThMant 6, chosen by flying goals 300000-300199
(``models/policies/README.md``)."""

PAPER_VTH_MANT = 6
"""The paper's hidden threshold as the file holds it: vThMant 6, 6/64."""

DITHER_SIGNS = np.outer([0.0, -1.0, 0.0, 1.0], [1.0, -1.0, 1.0]).ravel()
"""Per observation entry (``envs.mdp.observations``: velocity, rate, position error, attitude error, x y z each):
rate against attitude error, axes alternating; velocity and position error undithered."""


def default_dither(vth_mants) -> float:
    """The default amplitude for hidden thresholds of mantissas ``vth_mants`` (vThMant, in 1/64): in proportion
    to the largest, ``DITHER_AT_PAPER_THRESHOLD`` at vThMant 6, and 0 for a network without thresholds.

    The dead zone the dither works against is the threshold the chip runs, so the amplitude follows the file's
    mantissa, not the threshold asked for. On goals 300000-300199 the best amplitudes were near it at vThMant 3
    (+-0.00175: 0.031 cm / 0.041 deg) and 12 (+-0.007: 0.175 cm / 0.231 deg against 0.211 cm / 0.192 deg at twice
    it), and at vThMant 1 between none and +-0.0005 (0.012-0.013 cm, 0.017-0.019 deg); +-0.000875 there, the
    amplitude in proportion to the threshold asked for (0.025), cost 4-5 points of synaptic operations for 0.015 cm
    and 0.021 deg."""
    top = max((int(m) for m in vth_mants), default=0)
    return DITHER_AT_PAPER_THRESHOLD * top / PAPER_VTH_MANT
