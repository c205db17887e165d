"""Shared fixtures. Lava forks its model processes; keep torch single-threaded in tests so forks stay cheap."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
