"""The SDNN process open loop: its one-process model equals netx's blocks on lava's CPU models (and the emulator)
bit for bit, on both input paths and both SigmaDelta models; and on lava-dl's PilotNet ground truth through
``neuroflyer verify``."""

from pathlib import Path

import numpy as np
import pytest

from neuroflyer.apps.cli import main
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.network import load_network
from neuroflyer.netx.synthetic import episode_observations
from neuroflyer.netx.validate import load_astrobee_sdnn
from neuroflyer.processes.sdnn_run import run_sdnn

PILOTNET_GT = Path(__file__).resolve().parents[4] / "shared" / "peer" / "lavadl_pilotnet_sdnn_gt"
needs_pilotnet_gt = pytest.mark.skipif(
    not (PILOTNET_GT / "output.npy").is_file(), reason=f"{PILOTNET_GT} not found (the shared/ folder)"
)


def inputs(skip_layers: int, steps: int = 60) -> np.ndarray:
    """Held, quantized observations into the Input block (skip 0), or sparse 16-bit graded spikes (skip 1)."""
    if skip_layers == 0:
        codec = load_astrobee_sdnn(DEFAULT_NET)[1].codec
        obs = episode_observations(3, steps // 12, seed=5, limit=2.0)
        return codec.quantize(np.repeat(obs, 4, axis=0)[:steps])[0]
    rng = np.random.default_rng(6)
    return rng.integers(-(1 << 14), 1 << 14, size=(steps, 12)) * (rng.random((steps, 12)) < 0.3)


@pytest.mark.parametrize(("skip_layers", "sigma_delta"), [(0, "chip"), (1, "corrected")])
def test_one_process_equals_netx_and_the_emulator(skip_layers, sigma_delta):
    x = inputs(skip_layers)
    one = run_sdnn(DEFAULT_NET, x, skip_layers, sigma_delta, "one-process")
    netx = run_sdnn(DEFAULT_NET, x, skip_layers, sigma_delta, "netx")
    net = load_network(DEFAULT_NET, first_layer=skip_layers)
    ref = Emulator(net, sigma_delta=sigma_delta, check_limits=False).run(x)
    assert one.shape == (len(x), 6)
    assert np.array_equal(one, netx), f"{np.abs(one.astype(np.int64) - netx).max()=}"
    assert np.array_equal(one, ref)
    assert np.ptp(one) > 1000, "a constant output would make the comparison vacuous"
    other = Emulator(net, sigma_delta="corrected" if sigma_delta == "chip" else "chip").run(x)
    assert not np.array_equal(one, other), "the SigmaDelta model must matter on this input"


@needs_pilotnet_gt
def test_verify_runs_the_one_process_model_on_lava_dls_ground_truth(capsys):
    args = ["verify", str(PILOTNET_GT / "network.net"), "--input", str(PILOTNET_GT / "act0.npy")]
    assert main([*args, "--expect", str(PILOTNET_GT / "output.npy"), "--skip-layers", "1"]) == 0
    out = capsys.readouterr().out
    assert "Lava: largest |Lava - expected| difference: 0 integer units" in out
    assert (
        "one-process SDNN: the same layers; largest |one-process - Lava| difference: 0 integer units" in out
    )
    assert "one-process SDNN: largest |one-process - expected| difference: 0 integer units" in out


@needs_pilotnet_gt
@pytest.mark.slow
def test_the_corrected_one_process_model_misses_the_ground_truth_as_netx_does(capsys):
    args = ["verify", str(PILOTNET_GT / "network.net"), "--input", str(PILOTNET_GT / "input.npy")]
    assert main([*args, "--expect", str(PILOTNET_GT / "output.npy"), "--sigma-delta", "corrected"]) == 1
    lines = capsys.readouterr().out.splitlines()
    one = next(line for line in lines if "|one-process - expected|" in line)
    assert int(one.split("difference: ")[1].split()[0]) > 0, one
    assert any("|one-process - Lava| difference: 0 integer units" in line for line in lines)


def test_verify_on_a_generated_input_compares_the_one_process_model(capsys):
    assert main(["verify", str(DEFAULT_NET), "--steps", "40"]) == 0
    out = capsys.readouterr().out
    assert "one-process SDNN: largest |one-process - Lava| difference: 0 integer units" in out
