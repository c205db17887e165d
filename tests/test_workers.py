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


@pytest.mark.parametrize("address", ["bogus::", "host", "host:0", "host:70000", "a b:1", "ray://:1", "[x]:1"])
def test_a_ray_address_of_bad_syntax_is_refused_in_one_line(address):
    with pytest.raises(WorkersError) as info:
        WorkerPlan(ray=address)
    assert "\n" not in str(info.value) and "HOST:PORT" in str(info.value)
    for good in ("local", "", "auto", "127.0.0.1:6379", "ray://head.example:10001", "[::1]:6379"):
        assert WorkerPlan(ray=good).ray == good


def _closed_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again: nothing listens there


def test_an_unreachable_ray_address_is_one_line_within_the_connect_bound():
    pytest.importorskip("ray")
    from neuroflyer.ray_units import CONNECT_TIMEOUT_S

    address = f"127.0.0.1:{_closed_port()}"
    t0 = time.monotonic()
    with pytest.raises(WorkersError, match=f"no Ray cluster at {address}") as info:
        run_units(slow_square, range(2), WorkerPlan(ray=address))
    assert time.monotonic() - t0 < CONNECT_TIMEOUT_S + 5 and "\n" not in str(info.value)


JOIN_SCRIPT = """
import socket, sys
import neuroflyer.ray_units as ray_units
from neuroflyer.workers import WorkerPlan, WorkersError, run_units

ray_units.JOIN_TIMEOUT_S = 2.0
listener = socket.socket()
listener.bind(("127.0.0.1", 0))
listener.listen(1)  # accepts TCP, answers nothing: Ray would retry it for many minutes
try:
    run_units(abs, [1], WorkerPlan(ray=f"127.0.0.1:{listener.getsockname()[1]}"))
except WorkersError as exc:
    print(exc, file=sys.stderr)
    sys.exit(2)
"""


def test_an_address_that_never_joins_is_one_line_within_the_join_bound():
    """In a process of its own: the abandoned ``ray.init`` thread must not outlive the test's process."""
    import subprocess

    pytest.importorskip("ray")
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-c", JOIN_SCRIPT], capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and time.monotonic() - t0 < 30, done.stderr
    assert "did not let this process join within 2 s" in lines[-1]


def test_workers_and_ray_units_import_in_one_direction():
    """``ray_units`` needs only the shared ``worker_plan``; ``workers`` imports ``ray_units`` (issue 27)."""
    import ast
    from pathlib import Path

    def imported(name: str) -> set[str]:
        tree = ast.parse((Path(__file__).resolve().parents[1] / "neuroflyer" / f"{name}.py").read_text())
        return {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}

    assert "neuroflyer.workers" not in imported("ray_units")
    assert "neuroflyer.ray_units" in imported("workers")


# Last in the module: once the shared cluster is up, run_units joins it whatever the plan names.
@pytest.fixture(scope="module")
def ray_cluster():
    """One local Ray cluster of 2 CPUs for this module's Ray tests (a start costs 10-20 s); ``run_units`` joins
    it and leaves it up. This module's functions travel to Ray's workers by value (they cannot import it)."""
    import logging
    import signal as signals

    ray = pytest.importorskip("ray")
    saved = signals.getsignal(signals.SIGTERM)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    signals.signal(signals.SIGTERM, saved)  # ray.init installs its own
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        yield ray
    finally:
        ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
        ray.shutdown()


def test_units_on_a_local_ray_cluster_come_back_in_order(ray_cluster):
    delivered = []
    results = run_units(
        slow_square,
        range(6),
        WorkerPlan(workers=2, ray="local"),
        on_result=lambda i, r: delivered.append(i),
    )
    assert [r[0] for r in results] == [0, 1, 4, 9, 16, 25] and delivered == list(range(6))
    assert os.getpid() not in {r[1] for r in results}  # flown by Ray's workers


def test_a_killed_ray_task_is_one_line_naming_its_unit_after_the_earlier_units(ray_cluster):
    delivered = []
    with pytest.raises(WorkerLost) as info:
        run_units(die, range(3), WorkerPlan(ray="local"), on_result=lambda i, r: delivered.append(r))
    message = str(info.value)
    assert message.startswith("unit 2 of 3 (1): its Ray worker ended (") and "\n" not in message
    assert delivered == [0]  # what came before the lost unit was delivered: a command keeps it for --resume
    assert run_units(slow_square, range(2), WorkerPlan(ray="local"))[1][0] == 1  # the cluster still serves
