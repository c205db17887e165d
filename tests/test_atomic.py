"""Atomic writes: the final name holds the old file or the whole new one; a failed write is one error naming it."""

import errno
import os
import subprocess
import sys

import pytest

from neuroflyer import atomic
from neuroflyer.atomic import OutputWriteError, append_record, atomic_path, write_text


def test_a_failed_block_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "a.json"
    write_text(target, '{"old": 1}')
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text('{"new": ')
        raise RuntimeError("stopped half-way")
    assert target.read_text() == '{"old": 1}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_the_temporary_keeps_the_suffix_and_is_renamed_when_complete(tmp_path):
    target = tmp_path / "fig.png"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp.name.startswith(".fig.")
        tmp.write_bytes(b"whole")
        assert not target.exists()  # nothing under the final name until the block is done
    assert target.read_bytes() == b"whole" and not tmp.exists()


def test_an_oserror_is_one_error_naming_the_file(tmp_path):
    target = tmp_path / "results.json"
    with pytest.raises(OutputWriteError) as info, atomic_path(target):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert str(target) in str(info.value) and "No space left on device" in str(info.value)
    assert info.value.errno == errno.ENOSPC and "\n" not in str(info.value)


def test_temporaries_of_dead_processes_are_removed_and_live_ones_kept(tmp_path):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    dead_pid = int(dead.stdout)
    target = tmp_path / "model_3.pt"
    stale = atomic.temporary_name(target, dead_pid)
    live = atomic.temporary_name(target, os.getppid())
    other = tmp_path / f".other.{dead_pid}.tmp.pt"  # another file's temporary: not this write's business
    for p in (stale, live, other):
        p.write_bytes(b"part")
    atomic.write_bytes(target, b"checkpoint")
    assert not stale.exists() and live.exists() and other.exists()


def test_a_failing_append_is_cut_back_to_the_last_whole_record(tmp_path, monkeypatch):
    log = tmp_path / "episodes.jsonl"
    append_record(log, b'{"seed": 0}\n')
    real_write = os.write

    def full_disk(fd, data):  # the disk takes 5 bytes, then is full
        real_write(fd, bytes(data[:5]))
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", full_disk)
    with pytest.raises(OutputWriteError, match="episodes.jsonl: No space left on device"):
        append_record(log, b'{"seed": 1}\n')
    monkeypatch.setattr(os, "write", real_write)
    assert log.read_bytes() == b'{"seed": 0}\n'
    with pytest.raises(ValueError):
        append_record(log, b'{"seed": 2}')  # a record without its newline is refused


# ---------------------------------------------------------- nothing written through a link (issue 28, 3)
from damage import PLANTS, deadline, plant, tree_digests  # noqa: E402


@pytest.mark.parametrize("kind", PLANTS)
@pytest.mark.parametrize("how", ["write_text", "atomic_path", "append_record"])
def test_no_write_goes_through_a_link_or_a_fifo(tmp_path, kind, how):
    outside = tmp_path / "outside"
    outside.mkdir()
    target = tmp_path / "out.json"
    victim = plant(target, kind, outside)
    before = tree_digests(outside)
    with deadline(10), pytest.raises(OutputWriteError, match="not a regular file") as refused:
        if how == "write_text":
            write_text(target, "{}")
        elif how == "append_record":
            append_record(target, b"{}\n")
        else:
            with atomic_path(target) as tmp:
                tmp.write_text("{}")
    assert "\n" not in str(refused.value) and str(target) in str(refused.value)
    assert tree_digests(outside) == before and victim.exists() == (kind == "link")
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_link_planted_at_the_temporary_name_is_removed_not_followed(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    target = tmp_path / "out.json"
    victim = plant(atomic.temporary_name(target), "link", outside)
    before = tree_digests(outside)
    write_text(target, "{}")
    assert target.read_text() == "{}" and victim.exists() and tree_digests(outside) == before
