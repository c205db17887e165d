"""Small netx files for the netx tests (a module of its own: ``conftest`` is not importable by name)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

PILOTNET = Path(__file__).resolve().parents[3] / "shared" / "peer" / "pilotnet_sdnn_dense.net"
"""lava-dl's trained PilotNet dense layers, in the project's shared/ folder beside the repository (CI has it)."""

needs_pilotnet = pytest.mark.skipif(
    not PILOTNET.is_file(), reason=f"{PILOTNET} not found (the shared/ folder beside the repository)"
)
PILOTNET_GT = PILOTNET.parent / "lavadl_pilotnet_sdnn_gt"
"""lava-dl's own PilotNet SDNN test data (network, input.npy, act0.npy, output.npy), in the shared/ folder."""

needs_pilotnet_gt = pytest.mark.skipif(
    not (PILOTNET_GT / "output.npy").is_file(),
    reason=f"{PILOTNET_GT} not found (the shared/ folder beside the repository)",
)


def write_sdnn(path: Path, sizes: list[int], weights: list[np.ndarray], biases=None, vth=(0, 0)) -> Path:
    """A netx SDNN file written with h5py: Input(sizes[0]) -> Dense ... -> Output, weights in x64 units."""
    biases = biases or [None] * (len(weights) - 1)
    with h5py.File(path, "w") as h5:
        g = h5.create_group("layer/0")
        g.create_dataset("type", (1,), "S10", [b"input"])
        g.create_dataset("shape", data=np.array([sizes[0]]))
        g.create_dataset("neuron/type", data="SDNN")
        g.create_dataset("neuron/vThMant", data=vth[0])
        for i, w in enumerate(weights, start=1):
            g = h5.create_group(f"layer/{i}")
            g.create_dataset("type", (1,), "S10", [b"dense"])
            g.create_dataset("shape", data=np.array([w.shape[0]]))
            g.create_dataset("weight", data=np.asarray(w, dtype=np.float32))
            g.create_dataset("neuron/type", data="SDNN")
            g.create_dataset("neuron/vThMant", data=vth[1])
            if i == len(weights):
                g.create_dataset("neuron/sigma_output", data=True)
            elif biases[i - 1] is not None:
                g.create_dataset("bias", data=np.asarray(biases[i - 1], dtype=np.float32))
    return path
