"""The chip's arithmetic: lava 0.10.0's stock SigmaDelta (``--sigma-delta chip``, the default) reproduces
lava-dl's PilotNet SDNN ground truth exactly, both ways its tests feed it; the corrected model misses it."""

import pytest
from netx_helpers import PILOTNET_GT, needs_pilotnet_gt

from neuroflyer.apps.cli import main

WAYS = {
    # lava-dl's CPU test: input.npy into the in-graph Delta layer's a_in.
    "delta": ["--input", str(PILOTNET_GT / "input.npy")],
    # lava-dl's Loihi 2 test: the already delta-encoded act0.npy into the first layer, the Input block skipped.
    "skip_layers": ["--input", str(PILOTNET_GT / "act0.npy"), "--skip-layers", "1"],
}


def _verify(way: str, *extra: str) -> list[str]:
    return [
        "verify",
        str(PILOTNET_GT / "network.net"),
        *WAYS[way],
        "--expect",
        str(PILOTNET_GT / "output.npy"),
        *extra,
    ]


@needs_pilotnet_gt
@pytest.mark.parametrize("way", WAYS)
def test_chip_model_reproduces_lava_dls_ground_truth(way, capsys):
    assert main(_verify(way)) == 0
    out = capsys.readouterr().out
    assert "SigmaDelta model chip" in out
    assert "Lava: largest |Lava - expected| difference: 0 integer units" in out
    # The emulator does not model convolutions: it runs PilotNet's Dense layers on what Lava's layer 4 sent.
    assert "conv layers (1, 2, 3, 4), which the emulator does not model" in out
    assert "largest |emulator - Lava| difference: 0 integer units" in out
    assert "largest |emulator - expected| difference: 0 integer units" in out


@needs_pilotnet_gt
@pytest.mark.slow
@pytest.mark.parametrize("way", WAYS)
def test_corrected_model_misses_it(way, capsys):
    assert main(_verify(way, "--sigma-delta", "corrected")) == 1
    out = capsys.readouterr().out
    lava = next(line for line in out.splitlines() if line.startswith("Lava: "))
    assert int(lava.split("difference: ")[1].split()[0]) > 0, lava
    # Emulator and Lava still agree with each other on the corrected model.
    assert "largest |emulator - Lava| difference: 0 integer units" in out


@needs_pilotnet_gt
def test_peer_input_of_the_wrong_shape_is_one_line(tmp_path, capsys):
    import numpy as np

    np.save(tmp_path / "x.npy", np.zeros((10, 4)))
    rc = main(["verify", str(PILOTNET_GT / "network.net"), "--input", str(tmp_path / "x.npy")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "takes (*(100, 33, 3), T)" in err, err
