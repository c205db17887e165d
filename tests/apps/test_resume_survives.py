"""Issue 22: ``--resume`` after a torn line or a full disk equals the uninterrupted run, every episode once."""

import json
import os
import shutil
import subprocess
import sys
from collections import Counter

import pytest

ARGS = [
    "eval",
    "--backends",
    "pd",
    "--tasks",
    "undock,random",
    "--seeds",
    "3",
    "--no-progress",
    "--no-figures",
]
MEASURED = ("latency", "throughput")
"""Result keys measured in wall-clock time, which no two runs share; every other number must be identical."""

FULL_DISK = """
import errno, os, sys
out = os.path.realpath(sys.argv[1])
real_write, state = os.write, {"episode_writes": 0, "full": False}

def write(fd, data):
    try:
        target = os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        target = ""
    if target.startswith(out + os.sep):
        if target.endswith("episodes.jsonl"):
            state["episode_writes"] += 1
            if state["episode_writes"] == 2:  # the disk fills half-way through the second task's records
                real_write(fd, bytes(data[: len(data) // 2]))
                state["full"] = True
        if state["full"]:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return real_write(fd, data)

os.write = write
from neuroflyer.apps.cli import main
sys.exit(main(sys.argv[2:]))
"""


def neuroflyer(*args, driver=None):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    pre = ["-c", driver, str(args[args.index("--out") + 1])] if driver else ["-m", "neuroflyer.apps.cli"]
    return subprocess.run([sys.executable, *pre, *map(str, args)], capture_output=True, text=True, env=env)


def comparable(doc):
    if isinstance(doc, dict):
        return {k: comparable(v) for k, v in doc.items() if not any(m in k for m in MEASURED)}
    if isinstance(doc, list):
        return [comparable(v) for v in doc]
    return doc


def episodes(out):
    lines = (out / "episodes.jsonl").read_bytes().split(b"\n")
    assert lines[-1] == b""  # ends with a newline
    return Counter((r["backend"], r["task"], r["seed"]) for r in map(json.loads, lines[:-1]))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "out"
    done = neuroflyer(*ARGS, "--out", out)
    assert done.returncode == 0, done.stderr
    return out


def test_resume_drops_duplicates_and_a_torn_line_and_flies_that_episode_again(tmp_path, reference):
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(reference / "run.json", out / "run.json")
    lines = (reference / "episodes.jsonl").read_bytes().splitlines(keepends=True)
    # Two runs into one folder before the lock, then a kill in the middle of a write.
    (out / "episodes.jsonl").write_bytes(b"".join([*lines[:4], lines[1], lines[4][:100]]))
    done = neuroflyer(*ARGS, "--out", out, "--resume")
    assert done.returncode == 0, done.stderr
    said = [line for line in done.stderr.splitlines() if line.startswith("--resume:")]
    assert (
        len(said) == 1 and "1 duplicate record(s)" in said[0] and "torn last line (100 bytes" in said[0]
    ), said
    assert set(episodes(out).values()) == {1} and len(episodes(out)) == 6
    ours, theirs = (json.loads((d / "results.json").read_text()) for d in (out, reference))
    assert comparable(ours) == comparable(theirs)


def test_a_full_disk_is_one_line_and_resume_equals_the_uninterrupted_run(tmp_path, reference):
    out = tmp_path / "out"
    done = neuroflyer(*ARGS, "--out", out, driver=FULL_DISK)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert f"cannot write {out / 'episodes.jsonl'}: No space left on device" in lines[0]
    assert episodes(out) == Counter({("pd", "undock", s): 1 for s in range(3)})  # what was complete, whole
    done = neuroflyer(*ARGS, "--out", out, "--resume")
    assert done.returncode == 0, done.stderr
    assert set(episodes(out).values()) == {1} and len(episodes(out)) == 6
    ours, theirs = (json.loads((d / "results.json").read_text()) for d in (out, reference))
    assert comparable(ours) == comparable(theirs)
