"""The backends that fly an episode: the one list every command takes its choices from."""

BATCHED_BACKENDS = ("pd", "torch", "emulator")
"""Controllers that fly many robots at once in this process (``neuroflyer.envs.fly``)."""
LAVA_BACKENDS = ("lava-cpu", "loihi2")
"""Backends that fly inside a Lava process graph, one robot per run."""
BACKENDS = BATCHED_BACKENDS + LAVA_BACKENDS
SDNN_BACKENDS = ("emulator", *LAVA_BACKENDS)
"""Backends that fly the netx SDNN file (the others fly the torch checkpoint or the PD law)."""
