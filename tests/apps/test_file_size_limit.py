"""A write the kernel refuses (RLIMIT_FSIZE: EFBIG, as a full disk gives ENOSPC) is one line and exit 2, and
leaves neither part of the file nor a temporary."""

import os
import resource
import subprocess
import sys

import pytest

from neuroflyer.models.shipped import DEFAULT_POLICY


def limited(limit_bytes, *args):
    def preexec():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "neuroflyer.apps.cli", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, preexec_fn=preexec, timeout=600)


def test_fly_json_over_the_limit(tmp_path):
    out = tmp_path / "episode.json"
    done = limited(4096, "fly", "--backend", "pd", "--json", out)
    lines = done.stderr.strip().splitlines()
    assert (
        done.returncode == 2 and len(lines) == 1 and f"cannot write {out}: File too large" in lines[0]
    ), done.stderr
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_export_over_the_limit(tmp_path):
    out = tmp_path / "a.net"
    done = limited(20_000, "export", "--policy", DEFAULT_POLICY, "--out", out, "--calibration-seeds", "2")
    lines = done.stderr.strip().splitlines()
    assert (
        done.returncode == 2 and len(lines) == 1 and f"cannot write {out}: File too large" in lines[0]
    ), done.stderr
    assert os.listdir(tmp_path) == []
