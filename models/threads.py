"""torch's intra-op thread count set for a block of work and restored after it.

``torch.set_num_threads`` is process-wide: set bare, a benchmark's or a training run's choice would leak into
whatever runs next in the same process (an in-process CLI call, a test).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``n`` torch threads, then put back the previous count."""
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
