"""One writer per folder: a second is refused naming the holder, and the lock dies with its process."""

import os
import signal
import subprocess
import sys
import time

import pytest

from neuroflyer.folder_lock import LOCK_NAME, FolderBusyError, check_free, lock_folder

HOLD = (
    "import sys, time\n"
    "from neuroflyer.folder_lock import lock_folder\n"
    "lock_folder(sys.argv[1])\n"
    "print('locked', flush=True)\n"
    "time.sleep(60)\n"
)


@pytest.fixture
def holder(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    yield proc
    proc.kill()
    proc.wait()


def test_a_second_writer_is_refused_naming_the_folder_and_the_holder(tmp_path, holder):
    before = sorted(os.listdir(tmp_path))
    for attempt in (check_free, lock_folder):
        with pytest.raises(FolderBusyError) as info:
            attempt(tmp_path, "output directory")
        message = str(info.value)
        assert str(tmp_path) in message and f"process {holder.pid}" in message and "\n" not in message
    assert sorted(os.listdir(tmp_path)) == before == [LOCK_NAME]


def test_sigkill_of_the_holder_frees_the_folder_at_once(tmp_path, holder):
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    t0 = time.monotonic()
    with lock_folder(tmp_path):
        waited = time.monotonic() - t0
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
    assert waited < 1.0


def check_free_elsewhere(folder) -> subprocess.CompletedProcess:
    """``check_free`` on ``folder`` from another process."""
    code = "import sys; from neuroflyer.folder_lock import check_free; check_free(sys.argv[1])"
    return subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True, text=True)


def test_the_lock_is_reentrant_within_a_process_and_released_at_the_end(tmp_path):
    with lock_folder(tmp_path) as outer:
        assert lock_folder(tmp_path) is outer  # a command that checks its folder twice
        outer.release()
        check_free(tmp_path)  # our own lock is no obstacle to us
        probe = check_free_elsewhere(tmp_path)
        assert probe.returncode != 0 and "in use by process" in probe.stderr  # still held
    assert check_free_elsewhere(tmp_path).returncode == 0


# ---------------------------------------------------------- a planted lock file (issue 28, 3)
from damage import PLANTS, deadline, plant, tree_digests  # noqa: E402

from neuroflyer.folder_lock import LockFileError, holder_pid, release_all  # noqa: E402


@pytest.mark.parametrize("kind", [*PLANTS, "dir"])
def test_a_lock_file_that_is_not_a_regular_file_is_refused_and_nothing_outside_changes(tmp_path, kind):
    folder, outside = tmp_path / "out", tmp_path / "outside"
    folder.mkdir()
    outside.mkdir()
    victim = (folder / LOCK_NAME).mkdir() if kind == "dir" else plant(folder / LOCK_NAME, kind, outside)
    before = tree_digests(outside)
    try:
        with deadline(10):
            assert holder_pid(folder) is None
            for call in (check_free, lock_folder):
                with pytest.raises(LockFileError, match="not a regular file") as refused:
                    call(folder, "output folder")
                assert "\n" not in str(refused.value) and LOCK_NAME in str(refused.value)
    finally:
        release_all()
    assert tree_digests(outside) == before
    if kind == "link":
        assert victim.read_text() == "IMPORTANT USER DATA\n"
    if kind == "dangling":
        assert not victim.exists()
