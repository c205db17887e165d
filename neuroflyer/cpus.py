"""How many CPUs this process may use."""

import os


def available_cpus() -> int:
    """CPUs in this process's affinity mask (what taskset, cgroups' cpusets and containers allow).

    ``os.cpu_count()`` counts the machine's CPUs, which overcommits threads in a container or under taskset.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # platforms without sched_getaffinity
        return os.cpu_count() or 1
