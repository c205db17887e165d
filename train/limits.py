"""What one training run may ask of this machine: as many robots as half its memory holds."""

from __future__ import annotations

import os

BYTES_PER_ROBOT = 256 * 1024
"""Upper estimate of one simulated robot's memory in training (MuJoCo data, rollout storage, torch buffers)."""


def memory_bytes() -> int:
    """This machine's physical memory (a large figure where the platform does not say)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return 1 << 40


def max_num_envs() -> int:
    """Robots that fit half this machine's memory at ``BYTES_PER_ROBOT`` each."""
    return max(1, memory_bytes() // 2 // BYTES_PER_ROBOT)
