"""Issue 22's overwrite cases, as a user types them: exit 2, one line, and every file's sha256 unchanged."""

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY, POLICIES


def digests(folder: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()
    }


def neuroflyer(*args, cwd=None) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "neuroflyer.apps.cli", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=300)


@pytest.fixture
def copies(tmp_path):
    shutil.copy(DEFAULT_POLICY, tmp_path / "astrobee_ppo.pt")
    shutil.copy(DEFAULT_NET, tmp_path / "astrobee_sdnn.net")
    shutil.copy(DEFAULT_NET, tmp_path / "F.net")
    shutil.copy(DEFAULT_POLICY, tmp_path / "P.pt")
    return tmp_path


@pytest.mark.parametrize(
    "args, message",
    [
        (["fly", "--backend", "emulator", "--json", "{d}/astrobee_ppo.pt"], "holds a torch checkpoint"),
        (["fly", "--backend", "torch", "--json", "{d}/astrobee_sdnn.net"], "holds a netx (HDF5) file"),
        (
            ["fly", "--backend", "emulator", "--policy", "{d}/F.net", "--json", "{d}/F.net"],
            "input (--policy)",
        ),
        (["export", "--policy", "{d}/P.pt", "--out", "{d}/P.pt"], "input (--policy)"),
        (["export", "--policy", "{d}/P.pt", "--out", "{d}/astrobee_ppo.pt"], "holds a torch checkpoint"),
        (["fly", "--backend", "pd", "--json", "{d}/F.net"], "holds a netx (HDF5) file"),
    ],
)
def test_an_input_or_a_file_of_another_kind_is_never_replaced(copies, args, message):
    before = digests(copies)
    done = neuroflyer(*[a.format(d=copies) for a in args])
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and message in lines[0], done.stderr
    after = digests(copies)
    assert after == before
    target = Path(args[-1].format(d=copies)).name
    print(
        f"\n{' '.join(args[:2])} ... {target}: exit 2, sha256 {before[target][:16]} -> {after[target][:16]}"
    )


@pytest.mark.parametrize(
    "args",
    [
        ["fly", "--backend", "emulator", "--json", f"{POLICIES}/astrobee_ppo.pt"],
        ["fly", "--backend", "torch", "--json", f"{POLICIES}/astrobee_sdnn.net"],
        ["export", "--policy", DEFAULT_POLICY, "--out", f"{POLICIES}/astrobee_sdnn.net"],
        ["eval", "--backends", "torch", "--seeds", "1", "--out", POLICIES],
        ["demo", "--seeds", "1", "--out", POLICIES],
        ["train", "--num-envs", "4", "--iterations", "1", "--out", POLICIES],
        ["sweep", "--policy", DEFAULT_POLICY, "--thresholds", "0.1", "--seeds", "1", "--out", POLICIES],
    ],
    ids=["fly-json-ppo", "fly-json-sdnn", "export", "eval", "demo", "train", "sweep"],
)
def test_the_package_data_needs_the_flag(args):
    before = digests(POLICIES)
    names = sorted(os.listdir(POLICIES))
    done = neuroflyer(*args)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and "--allow-package-data" in lines[0], done.stderr
    after = digests(POLICIES)
    assert after == before and sorted(os.listdir(POLICIES)) == names
    print(f"\n{args[0]} into {POLICIES}: exit 2, " + ", ".join(f"{k} {v[:12]}" for k, v in after.items()))


# ---------------------------------------------------------- planted links and FIFOs (issue 28, 3)
from damage import plant, tree_digests  # noqa: E402

EVAL = ["eval", "--backends", "pd", "--tasks", "undock", "--seeds", "1", "--no-progress", "--no-figures"]

PLANTED = [
    ("eval", ".neuroflyer.lock", "fifo", [*EVAL, "--out", "{out}"]),
    ("eval", ".neuroflyer.lock", "dangling", [*EVAL, "--out", "{out}"]),
    ("eval", "episodes.jsonl", "link", [*EVAL, "--resume", "--out", "{out}"]),
    ("eval", "results.json", "link", [*EVAL, "--overwrite", "--out", "{out}"]),
    ("eval", "figures", "dir_link", [*EVAL[:-1], "--resume", "--out", "{out}"]),
    (
        "eval",
        "figures/fig1_position_error.png",
        "link",
        [*EVAL[:-1], "--out", "{out}"],
    ),  # refused at the write
    (
        "train",
        ".neuroflyer.lock",
        "link",
        ["train", "--num-envs", "16", "--iterations", "1", "--out", "{out}"],
    ),
    (
        "train",
        "config.json",
        "dangling",
        ["train", "--num-envs", "16", "--iterations", "1", "--out", "{out}"],
    ),
    ("fly", "flight.json", "link", ["fly", "--backend", "pd", "--json", "{out}/flight.json"]),
    (
        "export",
        "actor.net",
        "dangling",
        ["export", "--policy", str(DEFAULT_POLICY), "--out", "{out}/actor.net"],
    ),
    ("sweep", ".neuroflyer.lock", "fifo", ["sweep", "--policy", str(DEFAULT_POLICY), "--out", "{out}"]),
]


@pytest.mark.parametrize(
    ("command", "name", "kind", "argv"), PLANTED, ids=lambda v: v if isinstance(v, str) else ""
)
def test_a_planted_link_or_fifo_is_refused_and_nothing_outside_the_folder_changes(
    tmp_path, command, name, kind, argv
):
    out, outside = tmp_path / "out", tmp_path / "outside"
    (out / name).parent.mkdir(parents=True)
    outside.mkdir()
    victim = plant(out / name, kind, outside)
    before = tree_digests(outside)
    done = neuroflyer(*[a.format(out=out) for a in argv])  # a hang ends in TimeoutExpired, failing the test
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and Path(name).name in lines[0], done.stderr
    assert "symbolic link" in lines[0] or "FIFO" in lines[0], lines[0]  # refused for what was planted
    assert "Traceback" not in done.stderr + done.stdout
    assert tree_digests(outside) == before and victim.exists() == (kind in ("link", "dir_link"))
