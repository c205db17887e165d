"""lava-nc 0.10.0's ``Runtime``: the parts the safe runner (``neuroflyer.lava_runtime``) needs that have no public call.

lava 0.10.0 stops a runtime cleanly only after a run that succeeded; after a failure or an interrupt its
``stop()`` hangs (the runtime services have exited or are blocked). Ending such a run by hand needs:

- ``model_processes``: the OS processes the runtime forked, one ``SystemProcess`` (an ``mp.Process``) per model
  process and per runtime service, kept in ``Runtime._messaging_infrastructure.actors``.
- ``child_exception``: what a model process raised; lava only logs it and raises a generic ``RuntimeError``, but
  ``SystemProcess.exception`` holds the original exception and its traceback text.
- ``release_shared_memory``: ``MultiProcessing.stop()`` joins the actors, then shuts down the shared-memory
  manager that owns every ``/dev/shm/psm_*`` segment of the run's channels; where it raises, the manager is
  shut down directly, so the segments are unlinked whatever happened.
- ``stop_watchdog``: the port watchdog's manager (``Runtime._watchdog_manager``; a no-op unless
  ``use_watchdog`` is compiled in) owns processes of its own.
- ``mark_stopped``: ``Runtime.__del__`` calls ``stop()`` again while ``_is_started`` is set, which would block
  on the dead runtime services; a runtime ended by hand is marked stopped.
- ``actor_names``: which Lava process (or runtime service) each forked actor runs, for the runner's stall
  message, from the order in which ``Runtime.initialize`` forks them (``Runtime._executable``'s builders).

Each function accepts a runtime whose start-up failed part way (no message infrastructure yet, say) and then
does nothing. Nothing else in the project touches a private attribute of lava-nc.
"""

from __future__ import annotations

import importlib.metadata

from neuroflyer.compat import UnsupportedVersion, require_version

WRITTEN_FOR = "0.10.0"


LOIHI = "lava-loihi"
"""Intel's distribution for Loihi 2; ``./nf`` installs it from ``NF_LOIHI_WHEELS`` without its dependencies."""
WHAT_TO_DO = (
    "use a lava-loihi release built for lava-nc {want} (Intel's INRC download page lists which), put its wheels "
    "in the folder NF_LOIHI_WHEELS names and run ./nf again (docs/loihi2_first_run.md); or unset NF_LOIHI_WHEELS "
    "and fly on the CPU"
)


def loihi_needs() -> tuple[str, str] | None:
    """``(lava-loihi version, the lava-nc requirement it declares)`` where lava-loihi is installed, else None."""
    try:
        version = importlib.metadata.version(LOIHI)
        requires = importlib.metadata.requires(LOIHI) or []
    except importlib.metadata.PackageNotFoundError:
        return None
    wanted = [r.split(";")[0].strip() for r in requires if r.replace("_", "-").lower().startswith("lava-nc")]
    spec = wanted[0][len("lava-nc") :].strip(" ()") if wanted else ""
    return version, spec or "any"


def loihi_conflict(lava_nc: str | None = None) -> str | None:
    """Why the installed lava-loihi cannot run with this lava-nc (one line saying what to do), or None."""
    needs = loihi_needs()
    if needs is None:
        return None
    version, spec = needs
    found = lava_nc or _installed("lava-nc")
    if spec == "any" or _satisfies(found, spec):
        if found == WRITTEN_FOR:
            return None
        spec = f"{spec} (with lava-nc {found} installed)"
    return (
        f"lava-loihi {version} needs lava-nc {spec}, but neuroflyer runs on lava-nc {WRITTEN_FOR} exactly "
        f"(found {found}): " + WHAT_TO_DO.format(want=WRITTEN_FOR)
    )


def require() -> None:
    """Raise ``UnsupportedVersion`` unless lava-nc 0.10.0 is installed (the attributes below are its); where
    lava-loihi is installed, the message says which lava-nc it needs and what to do."""
    try:
        require_version("lava-nc", WRITTEN_FOR, "neuroflyer's Lava runtime shim")
    except UnsupportedVersion as exc:
        conflict = loihi_conflict()
        raise UnsupportedVersion(conflict or str(exc)) from None


def _installed(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _satisfies(version: str, spec: str) -> bool:
    try:
        from packaging.specifiers import SpecifierSet

        return SpecifierSet(spec).contains(version, prereleases=True)
    except Exception:  # no packaging, or a spec it cannot read: only an exact pin is understood
        return spec.lstrip("=") == version


def _infrastructure(runtime):
    return getattr(runtime, "_messaging_infrastructure", None) if runtime is not None else None


def model_processes(runtime) -> list:
    """The ``mp.Process`` objects this runtime forked (empty before its message infrastructure exists)."""
    infra = _infrastructure(runtime)
    return list(infra.actors) if infra is not None else []


def child_exception(runtime) -> tuple[BaseException, str] | None:
    """``(exception, traceback text)`` of the first model process that reported one, else None."""
    for actor in model_processes(runtime):
        try:
            reported = actor.exception
        except (OSError, EOFError, ValueError):  # its pipe is closed or broken: nothing to read
            continue
        if reported:
            return reported
    return None


def release_shared_memory(runtime) -> None:
    """Join the (already ended) model processes and unlink the run's shared memory; may raise."""
    infra = _infrastructure(runtime)
    if infra is None:
        return
    try:
        infra.stop()
    finally:
        # stop() shuts the manager down last, so anything it raised before left the segments linked.
        # lava's SharedMemoryManager.shutdown is idempotent (it drops its manager once shut down).
        if infra.smm is not None:
            infra.smm.shutdown()


def stop_watchdog(runtime) -> None:
    """Stop the watchdog manager's processes, if the runtime got as far as starting them; may raise."""
    watchdog = getattr(runtime, "_watchdog_manager", None) if runtime is not None else None
    if watchdog is not None:
        watchdog.stop()


def actor_names(runtime) -> dict[int, str]:
    """``{pid: "process name (ProcessModel class)"}`` for the runtime's actors (runtime services by class).

    ``Runtime.initialize`` forks one actor per ``PyProcessBuilder`` of ``_executable.proc_builders``, in that
    order, then one per runtime service builder (``_executable.runtime_service_builders``); ``mp.Process``
    drops its arguments once started, so the order is what ties an actor to its process.
    """
    from lava.magma.compiler.builders.py_builder import PyProcessBuilder

    executable = getattr(runtime, "_executable", None)
    procs = getattr(executable, "proc_builders", None) or {}
    services = getattr(executable, "runtime_service_builders", None) or {}
    labels = [
        f"{proc.name} ({builder.proc_model.__name__})"
        for proc, builder in procs.items()
        if isinstance(builder, PyProcessBuilder)
    ]
    labels += [getattr(b.rs_class, "__name__", "runtime service") for b in services.values()]
    actors = model_processes(runtime)
    return {a.pid: labels[i] if i < len(labels) else "?" for i, a in enumerate(actors)}


def mark_stopped(runtime) -> None:
    """Mark a runtime that was ended by hand as stopped, so that its ``__del__`` does not try again."""
    if runtime is not None:
        runtime._is_started = False
        runtime._is_running = False
