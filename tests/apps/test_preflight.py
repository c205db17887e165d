"""``neuroflyer preflight --backend lava-cpu``: every stage passes here, and each stage fails on a fault planted
in what the backend runs (a wrong file, a changed weight, a changed threshold, a clock that overstates the run),
the reference it is compared with left as it is."""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from neuroflyer.apps.cli import main

PEER = Path(__file__).resolve().parents[3] / "shared" / "peer" / "lavadl_pilotnet_sdnn_gt"
needs_peer = pytest.mark.skipif(
    not (PEER / "output.npy").is_file(), reason=f"{PEER} not found (shared/ folder)"
)
SHORT = ["preflight", "--backend", "lava-cpu", "--steps", "8", "--power-steps", "40"]


def _stages(capsys) -> list[str]:
    return [line for line in capsys.readouterr().out.splitlines() if line.startswith("stage ")]


@needs_peer
@pytest.mark.slow
def test_every_stage_passes_on_lava_cpu(capsys):
    assert main([*SHORT, "--peer", str(PEER)]) == 0
    lines = _stages(capsys)
    assert [line.split(":")[1].strip() for line in lines] == ["pass"] * 4, lines
    assert "largest |output - output.npy| 0 integer units" in lines[0]
    assert "largest |backend - emulator| 0 integer units" in lines[1]
    assert "largest |action - emulator's| 0" in lines[2]
    assert "the timing part only" in lines[3]


def test_without_peer_files_stage_1_is_skipped_and_a_missing_one_is_refused(tmp_path, capsys):
    assert main([*SHORT, "--peer", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "lacks network.net, act0.npy, output.npy" in err, err


def _garbage_act0(peer: Path) -> str:
    (peer / "act0.npy").write_bytes(bytes(range(256)) * 4)
    return "act0.npy is not a NumPy array"


def _pickled_act0(peer: Path) -> str:
    import pickle

    (peer / "act0.npy").write_bytes(pickle.dumps(np.zeros(3)))  # a pickle is never loaded
    return "act0.npy is not a NumPy array"


def _object_output(peer: Path) -> str:
    np.save(peer / "output.npy", np.array([{"a": 1}, None], dtype=object), allow_pickle=True)
    return "output.npy is not a NumPy array"


def _text_output(peer: Path) -> str:
    np.save(peer / "output.npy", np.array(["1", "2"]))
    return "output.npy holds <U1 values"


def _nan_output(peer: Path) -> str:
    np.save(peer / "output.npy", np.array([[1.0, np.nan]]))
    return "output.npy holds NaN"


def _empty_output(peer: Path) -> str:
    np.save(peer / "output.npy", np.zeros((1, 0)))
    return "output.npy has shape (1, 0)"


def _truncated_network(peer: Path) -> str:
    data = (peer / "network.net").read_bytes()
    (peer / "network.net").write_bytes(data[: len(data) // 2])
    return "network.net could not be opened as HDF5"


def _network_not_hdf5(peer: Path) -> str:
    (peer / "network.net").write_text("not a network")
    return "is not an HDF5 file"


@pytest.mark.parametrize(
    "damage",
    [
        _garbage_act0,
        _pickled_act0,
        _object_output,
        _text_output,
        _nan_output,
        _empty_output,
        _truncated_network,
        _network_not_hdf5,
    ],
)
def test_damaged_peer_data_is_one_line_and_exit_2_before_any_stage(tmp_path, capsys, damage):
    from neuroflyer.models.shipped import DEFAULT_NET

    peer = tmp_path / "peer"  # well-formed files of the peer's kinds (no shared/ needed), then one damaged
    peer.mkdir()
    shutil.copy(DEFAULT_NET, peer / "network.net")
    np.save(peer / "act0.npy", np.zeros((12, 4)))
    np.save(peer / "output.npy", np.zeros((6, 4)))
    expected = damage(peer)
    assert main([*SHORT, "--peer", str(peer)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err
    assert "stage " not in captured.out  # refused before stage 1


def _wrong_file(tmp_path, monkeypatch) -> list[str]:
    peer = tmp_path / "peer"
    shutil.copytree(PEER, peer)
    shutil.copy(PEER / "input.npy", peer / "act0.npy")  # the Delta layer's input, not the encoded one
    return ["--peer", str(peer)]


def _changed_weight(tmp_path, monkeypatch) -> list[str]:
    from lava.proc.dense.process import Dense

    real = Dense.__init__

    def init(self, *, weights, **kwargs):
        if weights.shape == (64, 12):  # the first Dense of the actor: one weight changed
            weights = np.array(weights)
            weights[0, 0] += 8
        real(self, weights=weights, **kwargs)

    monkeypatch.setattr(Dense, "__init__", init)
    return []


def _changed_threshold(tmp_path, monkeypatch) -> list[str]:
    from neuroflyer.processes.quantize.process import Quantize

    real = Quantize.__init__

    def init(self, **kwargs):
        real(self, **{**kwargs, "vth": kwargs["vth"] + (1 << 13)})  # the host encoder's threshold

    monkeypatch.setattr(Quantize, "__init__", init)
    return []


def _overstated_clock(tmp_path, monkeypatch) -> list[str]:
    from neuroflyer.processes import closed_loop

    real = closed_loop.run_graph

    def run_graph(*args, **kwargs):
        result, timing = real(*args, **kwargs)
        return result, {
            **timing,
            "run_s": 1e3 * timing["run_s"],
            "ms_per_lava_step": 1e3 * timing["ms_per_lava_step"],
        }

    monkeypatch.setattr(closed_loop, "run_graph", run_graph)
    return []


FAULTS = {
    "wrong-file": (_wrong_file, 1, "largest |output - output.npy|"),
    "changed-weight": (_changed_weight, 2, "largest |backend - emulator|"),
    "changed-threshold": (_changed_threshold, 3, "largest |action - emulator's|"),
    "overstated-clock": (_overstated_clock, 4, "against a run of"),
}


@needs_peer
@pytest.mark.parametrize(
    "fault", [f if f == "wrong-file" else pytest.param(f, marks=pytest.mark.slow) for f in FAULTS]
)
def test_each_stage_fails_on_its_planted_fault(tmp_path, monkeypatch, capsys, fault):
    plant, stage, numbers = FAULTS[fault]
    extra = plant(tmp_path, monkeypatch)
    if "--peer" not in extra:
        extra = ["--peer", str(PEER)]
    assert main([*SHORT, *extra]) == 1
    lines = _stages(capsys)
    assert len(lines) == stage, f"it did not stop at stage {stage}: {lines}"
    assert all(": pass" in line for line in lines[:-1]), lines
    assert lines[-1].startswith(f"stage {stage} ") and ": FAIL: " in lines[-1] and numbers in lines[-1], lines
    assert sys.modules  # the CLI returned normally; nothing else to clean
