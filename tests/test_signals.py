"""Stop signals: SIGTERM/SIGHUP as interrupts, signals held back (never dropped) while forking, and forked
children that die with their parent, even when it is killed with SIGKILL."""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import psutil
import pytest

from neuroflyer.signals import Terminated, deferred, terminate_as_interrupt


def _signal_self(signum: int) -> None:
    os.kill(os.getpid(), signum)
    time.sleep(0.05)  # the handler runs between bytecodes of the main thread


def test_sigterm_and_sighup_raise_terminated_with_their_number():
    for signum in (signal.SIGTERM, signal.SIGHUP):
        with pytest.raises(Terminated) as info, terminate_as_interrupt():
            _signal_self(signum)
        assert isinstance(info.value, KeyboardInterrupt) and info.value.signum == signum
        assert str(info.value) == f"stopped by {signal.Signals(signum).name}"
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL, "the handlers are put back"


def test_a_deferred_signal_is_raised_when_the_block_ends_not_dropped():
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            _signal_self(signal.SIGINT)
            reached.append("end of block")
    assert reached == ["end of block"]
    with pytest.raises(Terminated) as info, terminate_as_interrupt():
        with deferred():
            _signal_self(signal.SIGTERM)
            reached.append("end of second block")
    assert info.value.signum == signal.SIGTERM and reached[-1] == "end of second block"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_second_signal_interrupts_a_deferred_block_at_once():
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            _signal_self(signal.SIGINT)
            reached.append("after the first")
            _signal_self(signal.SIGINT)
            reached.append("after the second")
    assert reached == ["after the first"]


def test_a_deferred_signal_gives_way_to_the_error_that_ends_the_block():
    with pytest.raises(ValueError, match="the real cause"):
        with deferred():
            _signal_self(signal.SIGINT)
            raise ValueError("the real cause")
    with deferred(raise_after=False):
        _signal_self(signal.SIGINT)


def test_deferring_is_left_to_the_main_thread():
    seen = []

    def worker():
        with deferred():
            seen.append(signal.getsignal(signal.SIGINT))

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert seen == [signal.default_int_handler]


PARENT = textwrap.dedent(
    """
    import multiprocessing as mp, os, signal, time
    from neuroflyer.signals import children_die_with_parent

    def nap(ready):
        ready.set()  # past the fork hook
        time.sleep(60)

    ctx = mp.get_context("fork")
    ready = ctx.Event(), ctx.Event()
    with children_die_with_parent():
        inside = ctx.Process(target=nap, args=(ready[0],))
        inside.start()
    outside = ctx.Process(target=nap, args=(ready[1],))
    outside.start()
    assert all(r.wait(30) for r in ready)
    print(inside.pid, outside.pid, flush=True)
    time.sleep(60)
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_children_forked_inside_die_with_a_sigkilled_parent(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    outside = None
    try:
        inside_pid, outside_pid = (int(x) for x in proc.stdout.readline().split())
        inside, outside = psutil.Process(inside_pid), psutil.Process(outside_pid)
        # A terminal's Ctrl-C and hang-up reach the whole process group: only the parent acts on them.
        for signum in (signal.SIGINT, signal.SIGHUP):
            os.kill(inside_pid, signum)
        time.sleep(0.3)
        assert inside.is_running() and inside.status() != psutil.STATUS_ZOMBIE
        proc.kill()
        proc.wait(10)
        inside.wait(5)  # raises TimeoutExpired if the child outlived its parent
        assert not inside.is_running()
        assert outside.is_running(), "a child forked outside the block is not touched"
    finally:
        if proc.poll() is None:
            proc.kill()
        if outside is not None and outside.is_running():
            outside.kill()


def test_children_forked_inside_end_on_sigterm():
    import multiprocessing as mp

    from neuroflyer.signals import children_die_with_parent

    with terminate_as_interrupt(), children_die_with_parent():
        # The parent's Python SIGTERM handler is inherited by a fork; the child must not run it.
        child = mp.get_context("fork").Process(target=time.sleep, args=(60,))
        child.start()
    time.sleep(0.3)  # a signal that lands before the fork hook has run is dropped by Python's fork handling
    child.terminate()
    child.join(5)
    assert child.exitcode == -signal.SIGTERM


def test_a_stop_a_library_turns_into_another_error_is_still_reported_as_the_stop(monkeypatch, capsys):
    from neuroflyer.apps import cli, fly

    def run(args):
        try:
            _signal_self(signal.SIGTERM)
        except Terminated as exc:  # what numpy does with a signal inside its C extension's import
            raise ImportError("Importing the numpy C-extensions failed.") from exc

    monkeypatch.setattr(fly, "run", run)
    assert cli.main(["fly"]) == 143
    assert capsys.readouterr().err.strip() == "neuroflyer: stopped by SIGTERM"
    with pytest.raises(ImportError):  # without a signal, the error is the error
        monkeypatch.setattr(fly, "run", lambda args: __import__("no_such_module_here"))
        cli.main(["fly"])


EXEC_PARENT = textwrap.dedent(
    """
    import subprocess, sys, time
    from neuroflyer.signals import exec_dies_with_parent

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], preexec_fn=exec_dies_with_parent())
    print(child.pid, flush=True)
    time.sleep(60)
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_program_started_with_exec_dies_with_parent_ends_with_a_sigkilled_parent(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(EXEC_PARENT)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    child = None
    try:
        child = psutil.Process(int(proc.stdout.readline()))
        assert child.is_running()
        proc.kill()
        proc.wait(10)
        child.wait(5)  # raises TimeoutExpired if the program outlived the process that started it
    finally:
        if proc.poll() is None:
            proc.kill()
        if child is not None and child.is_running():
            child.kill()
