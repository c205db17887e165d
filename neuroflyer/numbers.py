"""What counts as an integer and as a number in a value read from a file: the one test every reader uses."""

from __future__ import annotations

import math

import numpy as np


def is_int(value) -> bool:
    """An integer (Python's or numpy's), not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def is_number(value) -> bool:
    """A finite int or float (Python's or numpy's), not a bool."""
    return (
        isinstance(value, int | float | np.integer | np.floating)
        and not isinstance(value, bool | np.bool_)
        and math.isfinite(value)
    )
