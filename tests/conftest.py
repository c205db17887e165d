"""Shared fixtures. Lava forks its model processes; keep torch single-threaded in tests so forks stay cheap."""

import os
import signal

os.environ.setdefault("OMP_NUM_THREADS", "1")

# A suite started in the background by a script (`./nf pytest &`, nohup) inherits Ctrl-C ignored, and Python
# keeps it ignored; the tests of what Ctrl-C does, here and in the commands they start, need its default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
