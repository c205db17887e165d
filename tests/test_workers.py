"""``neuroflyer.workers.run_units``: results and deliveries in the units' order whatever order they finish in,
a unit's error raised naming it after the units before it, the rest stopped; 1 worker runs here; workers may
fork (Lava does); a missing Ray is one line naming the install step."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time

import pytest

from neuroflyer.workers import UnitError, WorkerLost, WorkerPlan, WorkersError, default_workers, run_units


def slow_square(unit):
    """Later units finish first: unit i sleeps (3 - i) / 10 s."""
    time.sleep(max(0, 3 - unit) / 10)
    return unit * unit, os.getpid()


def fail_at_two(unit):
    index, folder = unit
    if index == 2:
        time.sleep(0.3)
        raise ValueError("boom")
    if index > 2:
        time.sleep(30)  # stopped long before
    open(os.path.join(folder, f"done-{index}"), "w").close()
    return index


def fork_a_child(unit):
    child = mp.get_context("fork").Process(target=time.sleep, args=(0.01,))
    child.start()
    child.join()
    return child.exitcode


def die(unit):
    if unit == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return unit


class Unpicklable(Exception):
    def __init__(self, a, b):  # pickles as cls(*args): one argument short
        super().__init__(f"{a} {b}")


def raise_unpicklable(unit):
    raise Unpicklable("x", unit)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_results_and_deliveries_come_in_the_units_order(workers):
    delivered, progress = [], []
    results = run_units(
        slow_square,
        range(5),
        WorkerPlan(workers=workers),
        on_result=lambda i, r: delivered.append((i, r[0])),
        progress=lambda done, total: progress.append((done, total)),
    )
    assert [r[0] for r in results] == [0, 1, 4, 9, 16]
    assert delivered == [(i, i * i) for i in range(5)]
    assert progress == [(d, 5) for d in range(1, 6)]
    pids = {r[1] for r in results}
    if workers == 1:
        assert pids == {os.getpid()}  # in this process, no pool
    else:
        assert os.getpid() not in pids and len(pids) <= workers


def test_a_failed_unit_is_raised_naming_it_after_the_earlier_units_and_the_rest_is_stopped(tmp_path):
    delivered = []
    units = [(i, str(tmp_path)) for i in range(5)]
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=r"^unit 3 of 5 \(\(2, .*\)\): boom$") as info:
        run_units(fail_at_two, units, WorkerPlan(workers=2), on_result=lambda i, r: delivered.append(i))
    assert time.monotonic() - t0 < 15, "the units after the failure were not stopped"
    assert delivered == [0, 1]
    assert sorted(os.listdir(tmp_path)) == ["done-0", "done-1"]
    assert "fail_at_two" in info.value.worker_traceback


def test_serial_raises_the_units_error_as_it_is(tmp_path):
    with pytest.raises(ValueError, match="^boom$"):
        run_units(fail_at_two, [(i, str(tmp_path)) for i in range(3)], WorkerPlan())


def test_workers_are_not_daemonic_and_may_fork():
    assert run_units(fork_a_child, range(2), WorkerPlan(workers=2)) == [0, 0]


def test_a_killed_worker_is_an_error_naming_its_unit():
    with pytest.raises(
        WorkerLost, match=r"unit 2 of 3 \(1\): its worker process ended \(killed by SIGKILL\)"
    ):
        run_units(die, range(3), WorkerPlan(workers=2))


def test_an_error_that_does_not_pickle_comes_back_by_name():
    with pytest.raises(UnitError, match=r"unit 1 of 2 \(0\): Unpicklable: x 0"):
        run_units(raise_unpicklable, range(2), WorkerPlan(workers=2))


def test_no_worker_is_left_after_a_run():
    import psutil

    run_units(slow_square, range(4), WorkerPlan(workers=2))
    left = [
        c
        for c in psutil.Process().children(recursive=True)
        if "resource_tracker" not in " ".join(c.cmdline())
    ]
    assert left == []


def test_a_plan_needs_a_worker_and_the_default_is_the_cpus_allowed():
    with pytest.raises(WorkersError, match="at least 1"):
        WorkerPlan(workers=0)
    assert default_workers() == len(os.sched_getaffinity(0))


def test_a_missing_ray_is_one_line_naming_the_install_step(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(WorkersError) as info:
        run_units(slow_square, range(2), WorkerPlan(ray="local"))
    message = str(info.value)
    assert "\n" not in message and "pip install 'ray==2.40.0'" in message


def test_the_ray_version_named_is_the_locked_one():
    from pathlib import Path

    from neuroflyer.ray_units import RAY_VERSION

    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert f'"ray=={RAY_VERSION}"' in pyproject


def test_units_on_a_local_ray_cluster_come_back_in_order():
    import math

    pytest.importorskip("ray")
    delivered = []
    # A function Ray's workers can import (this test module is not on their path).
    results = run_units(
        math.factorial,
        range(6),
        WorkerPlan(workers=2, ray="local"),
        on_result=lambda i, r: delivered.append(i),
    )
    assert results == [1, 1, 2, 6, 24, 120] and delivered == list(range(6))
