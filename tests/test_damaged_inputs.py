"""Generated damaged netx files and checkpoints (``damage``): every one is read into a usable object or refused
with one ``NeuroflyerError`` line naming the file, in process and through the commands, within a time bound.

The default run takes a spread-out sample; ``-m slow`` runs every case through the reader and a larger sample
through the commands (``damage_matrix`` runs the full matrix of the issue's figures).
"""

from __future__ import annotations

import time

import pytest
from damage import (
    checkpoint_cases,
    hostile_checkpoint_cases,
    hostile_netx_cases,
    netx_cases,
    outcome_ok,
    sample,
    v2_copy,
)
from damage_matrix import run_command

from neuroflyer.errors import NeuroflyerError
from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY

READ_BOUND_S = 10.0
"""The most one file's reading may take on a loaded machine (it takes milliseconds)."""


@pytest.fixture(scope="module")
def v2_net(tmp_path_factory):
    return v2_copy(DEFAULT_NET, tmp_path_factory.mktemp("v2") / "v2.net")


def _read_netx(path):
    from neuroflyer.netx.validate import load_astrobee_sdnn

    load_astrobee_sdnn(path)


def _load_policy(path):
    from neuroflyer.models.actor import load_policy

    load_policy(path)


def _read_for_resuming(path):
    from neuroflyer.train.checkpoint import read_training_checkpoint

    read_training_checkpoint(path)


def _check_reader(read, cases, src, tmp_path) -> int:
    refused = 0
    for name, make in cases:
        path = tmp_path / f"{name}.bin"
        make(src, path)
        t0 = time.perf_counter()
        try:
            read(path)
        except NeuroflyerError as exc:
            refused += 1
            text = str(exc)
            assert "\n" not in text and path.name in text, (name, text)
        assert time.perf_counter() - t0 < READ_BOUND_S, name
    return refused


def test_damaged_netx_files_are_read_or_refused_in_one_line(tmp_path, v2_net):
    v1 = sample(netx_cases(DEFAULT_NET), 50, seed=1)
    v2 = sample(netx_cases(v2_net), 50, seed=2)
    refused = _check_reader(_read_netx, v1, DEFAULT_NET, tmp_path) + _check_reader(
        _read_netx, v2, v2_net, tmp_path
    )
    assert refused >= 70, "most damage must be caught; a reader that accepts everything fails here"


def test_damaged_checkpoints_are_read_or_refused_in_one_line(tmp_path):
    cases = sample(checkpoint_cases(DEFAULT_POLICY), 16, seed=3)
    for_policy = _check_reader(_load_policy, cases, DEFAULT_POLICY, tmp_path)
    for_resuming = _check_reader(_read_for_resuming, cases, DEFAULT_POLICY, tmp_path)
    # a byte flip inside a tensor's data can leave a valid checkpoint; the policy alone ignores the optimiser
    assert for_resuming >= len(cases) - 4 and for_policy >= len(cases) // 4, (for_policy, for_resuming)


@pytest.mark.slow
def test_every_damaged_checkpoint_is_read_or_refused(tmp_path):
    cases = checkpoint_cases(DEFAULT_POLICY)
    _check_reader(_load_policy, cases, DEFAULT_POLICY, tmp_path)
    _check_reader(_read_for_resuming, cases, DEFAULT_POLICY, tmp_path)


@pytest.mark.slow
def test_every_damaged_netx_file_is_read_or_refused(tmp_path, v2_net):
    _check_reader(_read_netx, netx_cases(DEFAULT_NET), DEFAULT_NET, tmp_path)
    _check_reader(_read_netx, netx_cases(v2_net), v2_net, tmp_path)


CLI_CASES = [
    ("netx", "flip_32_bytes_1", ["fly", "--backend", "emulator", "--policy", "{f}"]),
    ("netx", "layer.1.neuron.vThMant=nan", ["verify", "{f}"]),
    ("netx2", "attr_neuroflyer.host.ramp_steps=big_int", ["fly", "--backend", "emulator", "--policy", "{f}"]),
    ("ckpt", "model_state=str", ["export", "--policy", "{f}", "--out", "{tmp}/out.net"]),
    ("ckpt", "optimizer_lr=nan", ["train", "--resume", "{f}", "--num-envs", "16", "--out", "{tmp}/run"]),
]


@pytest.mark.parametrize(("kind", "case", "argv"), CLI_CASES, ids=[c[1] for c in CLI_CASES])
def test_the_commands_refuse_damaged_files_in_one_line(kind, case, argv, tmp_path, v2_net):
    src = {"netx": DEFAULT_NET, "netx2": v2_net, "ckpt": DEFAULT_POLICY}[kind]
    cases = dict(checkpoint_cases(src) if kind == "ckpt" else netx_cases(src))
    path = tmp_path / f"{case}.bin"
    cases[case](src, path)
    rc, output, seconds = run_command([a.format(f=path, tmp=tmp_path) for a in argv], timeout_s=120)
    assert rc == 2 and outcome_ok(rc, output) is None and path.name in output, output


# ------------------------------------------------------------------------- hostile files (issue 28, 1 and 8)
@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """Every hostile checkpoint (``damage.hostile_checkpoint_cases``), written once, and the marker file its
    payload would write."""
    d = tmp_path_factory.mktemp("hostile")
    marker = d / "MARKER"
    files = {}
    for name, make in hostile_checkpoint_cases(marker):
        files[name] = d / f"{name}.pt"
        make(DEFAULT_POLICY, files[name])
    assert not marker.exists()
    return marker, files


def _trim(path):
    from neuroflyer.models.trim import trim_checkpoint

    trim_checkpoint(path, path.with_name(f"{path.stem}.trimmed.pt"))


def _nf_load_actor(path):
    import neuroflyer as nf

    nf.load_actor(path)


CHECKPOINT_READERS = {
    "load_policy": _load_policy,
    "read_training_checkpoint": _read_for_resuming,
    "nf.load_actor": _nf_load_actor,
    "trim_checkpoint": _trim,
}
"""Every function that reads a checkpoint (export, fly, eval, finetune, sweep, the study and trim read
through these)."""


def test_the_hostile_payloads_are_live(hostile, tmp_path):
    """The probe is real: torch's unrestricted load of one of them writes its marker."""
    import torch
    from damage import hostile_checkpoint_cases

    marker = tmp_path / "MARKER"
    make = dict(hostile_checkpoint_cases(marker))["shipped_plus_os.system"]
    make(DEFAULT_POLICY, tmp_path / "live.pt")
    torch.load(tmp_path / "live.pt", weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("reader", CHECKPOINT_READERS, ids=list(CHECKPOINT_READERS))
def test_no_checkpoint_runs_code_in_any_reader(hostile, reader):
    marker, files = hostile
    for name, path in files.items():
        with pytest.raises(NeuroflyerError) as refused:
            CHECKPOINT_READERS[reader](path)
        text = str(refused.value)
        assert "\n" not in text and path.name in text, (name, text)
        assert not marker.exists(), f"{reader} ran the payload of {name}"
    assert not list(marker.parent.glob("*.trimmed.pt"))


HOSTILE_COMMANDS = [
    ("export", ["export", "--policy", "{f}", "--out", "{d}/out.net"]),
    (
        "train --resume",
        ["train", "--resume", "{f}", "--num-envs", "16", "--iterations", "1", "--out", "{d}/run"],
    ),
    ("fly torch", ["fly", "--backend", "torch", "--policy", "{f}"]),
    pytest.param(
        "eval",
        [
            "eval",
            "--backends",
            "torch",
            "--tasks",
            "undock",
            "--seeds",
            "1",
            "--policy",
            "{f}",
            "--out",
            "{d}/e",
        ],
        marks=pytest.mark.slow,
    ),
    pytest.param("finetune", ["finetune", "--policy", "{f}", "--out", "{d}/ft.net"], marks=pytest.mark.slow),
    pytest.param("sweep", ["sweep", "--policy", "{f}", "--out", "{d}/sweep"], marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("label", "argv"), HOSTILE_COMMANDS, ids=lambda v: v if isinstance(v, str) else "")
def test_no_command_runs_code_from_a_checkpoint(label, argv, hostile, tmp_path):
    marker, files = hostile
    path = files["shipped_plus_os.system"]  # passes every structure check once loaded
    rc, output, _ = run_command([a.format(f=path, d=tmp_path) for a in argv], timeout_s=180)
    assert rc == 2 and outcome_ok(rc, output) is None and path.name in output, output
    assert not marker.exists(), f"{label} ran the payload"
    assert not (tmp_path / "out.net").exists() and not (tmp_path / "run").exists()


def test_hostile_netx_files_are_refused_in_one_line(tmp_path):
    """External links, external or virtual storage, soft links, plugin filters: refused by every reader."""
    from neuroflyer.processes.policy import SdnnPolicy

    outside = tmp_path / "outside"
    outside.mkdir()
    cases = hostile_netx_cases(outside)
    refused = _check_reader(_read_netx, cases, DEFAULT_NET, tmp_path)
    assert refused == len(cases)
    for name, _ in cases:
        with pytest.raises(NeuroflyerError, match="must hold all its data itself"):
            SdnnPolicy.load(tmp_path / f"{name}.bin")


def test_a_hostile_netx_file_is_refused_by_fly(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    path = tmp_path / "ext.net"
    dict(hostile_netx_cases(outside))["external_link"](DEFAULT_NET, path)
    rc, output, _ = run_command(["fly", "--backend", "emulator", "--policy", str(path)], timeout_s=120)
    assert rc == 2 and outcome_ok(rc, output) is None and "external link" in output, output


# ------------------------------------------------------ inputs that are not files (issue 28, 14 and 15)
def _not_files(tmp_path):
    import os

    (tmp_path / "a_dir").mkdir()
    os.mkfifo(tmp_path / "a_fifo")
    (tmp_path / "a_link").symlink_to(tmp_path / "nothing")
    return {"a_dir": "is a directory", "a_fifo": "is a FIFO", "a_link": "symbolic link to nothing"}


def test_an_input_that_is_not_a_file_is_named_as_what_it_is(tmp_path):
    from damage import deadline

    import neuroflyer.models.actor  # noqa: F401 - imported before the deadline, which bounds the reads only
    import neuroflyer.netx.validate  # noqa: F401
    from neuroflyer.paths import check_input_file

    for name, said in _not_files(tmp_path).items():
        for read in (check_input_file, lambda p, what: _load_policy(p), lambda p, what: _read_netx(p)):
            with deadline(10), pytest.raises(NeuroflyerError, match=said) as refused:
                read(tmp_path / name, "--policy")
            assert "\n" not in str(refused.value) and "does not exist" not in str(refused.value)


EVAL_NET = ["eval", "--backends", "emulator", "--tasks", "undock", "--seeds", "1", "--out", "{d}/e", "--net"]
NOT_FILE_COMMANDS = [
    ("a_fifo", ["export", "--policy", str(DEFAULT_POLICY), "--calibration-obs", "{p}", "--out", "{d}/o.net"]),
    ("a_fifo", ["fly", "--backend", "emulator", "--policy", "{p}"]),
    ("a_dir", [*EVAL_NET, "{p}"]),
]


@pytest.mark.parametrize(
    ("name", "argv"), NOT_FILE_COMMANDS, ids=[f"{n}-{a[0]}" for n, a in NOT_FILE_COMMANDS]
)
def test_a_fifo_or_a_folder_given_as_an_input_is_refused_at_once(tmp_path, name, argv):
    said = _not_files(tmp_path)[name]
    rc, output, _ = run_command([a.format(p=tmp_path / name, d=tmp_path) for a in argv], timeout_s=120)
    assert rc == 2 and outcome_ok(rc, output) is None and said in output, output
    assert not (tmp_path / "o.net").exists()
