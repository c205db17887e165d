"""Each robot's Lava step since its episode began, as the emulator's host feeds it (the ramp and the dither read
it): one int while every robot agrees, as after a full reset, else an int64 array.

Robots reset together stay in step, so the int is the common case, and reading or advancing it costs no numpy
call (a reduction over a few robots costs more than the step's arithmetic).
"""

from __future__ import annotations

import numpy as np


class EpisodeClock:
    """The 1-based Lava step each of ``batch`` robots is at (0: none yet since its reset)."""

    def __init__(self, batch: int) -> None:
        self.batch = int(batch)
        self._t: int | None = 0
        self._steps: np.ndarray | None = None

    def reset(self, cols=None) -> None:
        """Zero the clock of robots ``cols`` (indices or a boolean mask; None: all)."""
        if cols is None:
            self._t, self._steps = 0, None
            return
        steps = self.steps()
        steps[cols] = 0
        if steps.min() == steps.max():
            self._t, self._steps = int(steps[0]), None
        else:
            self._t, self._steps = None, steps

    def advance(self) -> None:
        """One Lava step for every robot."""
        if self._steps is None:
            self._t += 1
        else:
            self._steps += 1

    def now(self) -> int | np.ndarray:
        """The step: one int where every robot agrees, else the (B,) array (the clock's own, not a copy)."""
        return self._t if self._steps is None else self._steps

    def steps(self) -> np.ndarray:
        """(B,) int64, a copy."""
        return np.full(self.batch, self._t, np.int64) if self._steps is None else self._steps.copy()

    def min(self) -> int:
        return self._t if self._steps is None else int(self._steps.min())

    def max(self) -> int:
        return self._t if self._steps is None else int(self._steps.max())
