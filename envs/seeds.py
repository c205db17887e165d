"""Episode seeds: what a seed is (a 32-bit integer), and where the held-out goals start.

Each use draws from its own range, so that no goal serves two purposes: calibration from 6000
(``netx.calibration``), fine-tuning from 20000 (``netx.finetune``), evaluation from ``HELD_OUT_SEED0``, the
recipe's tuning from 300000; training draws its goals from its own generator.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from neuroflyer.envs.astrobee_env import EnvError

SEED_MAX = 2**32 - 1
"""numpy's and MuJoCo's seeds are 32-bit."""
HELD_OUT_SEED0 = 100_000
"""First held-out goal seed (``fly``'s default, ``eval --seed-offset``'s documented use): neither training,
calibration nor fine-tuning draws these."""


def check_seeds(seeds: Iterable[int]) -> list[int]:
    """``seeds`` as a list of ints, each in [0, ``SEED_MAX``].

    Raises:
        EnvError: a string or a lone number (not a sequence of seeds), a seed that is not an integer
            (a float, a bool), outside the range, or no seed at all.
    """
    if isinstance(seeds, str | bytes) or not isinstance(seeds, Iterable):
        raise EnvError(f"seeds must be a sequence of integers, e.g. [{HELD_OUT_SEED0}], not {seeds!r}")
    checked = []
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise EnvError(f"a seed must be an integer, got {seed!r} ({type(seed).__name__})")
        if not 0 <= seed <= SEED_MAX:
            raise EnvError(f"a seed must be from 0 to {SEED_MAX} (32 bits), got {seed}")
        checked.append(int(seed))
    if not checked:
        raise EnvError("at least one seed is needed")
    return checked
