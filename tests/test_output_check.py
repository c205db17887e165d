"""The one output check: kinds read from the content, inputs, and the package's data behind its flag."""

import json

import h5py
import numpy as np
import pytest
import torch

from neuroflyer import paths
from neuroflyer.paths import OutputPathError, check_output, file_kind, package_data_dir


def test_kinds_come_from_the_content_not_the_suffix(tmp_path):
    with h5py.File(tmp_path / "a.json", "w") as h5:
        h5["x"] = 1
    torch.save({"w": torch.zeros(2)}, tmp_path / "b.net")
    np.savez(tmp_path / "c.pt", a=np.zeros(2))
    (tmp_path / "d.net").write_text(json.dumps({"a": 1}))
    (tmp_path / "e.pt").write_text("notes")
    (tmp_path / "f.json").write_bytes(b"")
    kinds = {p.name: file_kind(p) for p in sorted(tmp_path.iterdir())}
    assert kinds == {
        "a.json": paths.HDF5,
        "b.net": paths.TORCH,
        "c.pt.npz": paths.NPZ,
        "d.net": paths.JSON,
        "e.pt": paths.TEXT,
        "f.json": None,
    }


def test_another_kind_an_input_or_the_package_data_is_refused(tmp_path):
    net = tmp_path / "policy.net"
    with h5py.File(net, "w") as h5:
        h5["x"] = 1
    with pytest.raises(OutputPathError, match="holds a netx"):
        check_output(net, "--json", paths.JSON)
    with pytest.raises(OutputPathError, match=r"input \(--policy\)"):
        check_output(tmp_path / "." / "policy.net", "--out", paths.HDF5, [("--policy", net)])
    check_output(net, "--out", paths.HDF5)  # a netx file may replace a netx file
    check_output(tmp_path / "empty.json", "--json", paths.JSON)
    data = package_data_dir()
    assert (data / "astrobee_ppo.pt").is_file()
    for out, folder in ((data / "new.json", False), (data, True), (data / "sub", True)):
        with pytest.raises(OutputPathError, match="--allow-package-data"):
            check_output(out, "--out", paths.JSON, folder=folder)
    check_output(data / "new.json", "--out", paths.JSON, allow_package_data=True)
    assert not (data / "new.json").exists()
