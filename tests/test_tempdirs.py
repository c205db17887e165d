"""A run's temporary folder goes when it ends; one of a run that no longer exists goes with the next run."""

import os
import subprocess
import sys

import pytest

from neuroflyer.tempdirs import run_tempdir


def test_the_folder_is_named_after_the_process_and_removed_at_the_end(tmp_path):
    with pytest.raises(KeyboardInterrupt), run_tempdir("neuroflyer-lava-", tmp_path) as d:
        assert d.name.startswith(f"neuroflyer-lava-{os.getpid()}-")
        (d / "record.npy").write_bytes(b"x")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_a_sigkilled_runs_folder_is_removed_by_the_next_run(tmp_path):
    code = (
        "import os, sys\n"
        "from neuroflyer.tempdirs import run_tempdir\n"
        "with run_tempdir('neuroflyer-lava-', sys.argv[1]) as d:\n"
        "    (d / 'record.npy').write_bytes(b'x')\n"
        "    print(d, flush=True)\n"
        "    os.kill(os.getpid(), 9)\n"
    )
    killed = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True)
    assert killed.returncode == -9
    left = tmp_path / os.path.basename(killed.stdout.strip())
    assert (left / "record.npy").exists()  # SIGKILL: nothing could clean up
    alive = tmp_path / f"neuroflyer-lava-{os.getppid()}-keep"
    alive.mkdir()
    with run_tempdir("neuroflyer-lava-", tmp_path):
        assert not left.exists() and alive.exists()
