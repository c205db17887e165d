"""Fly (backend, task, dynamics) jobs and turn every finished episode into a record, appended at once.

``fly_jobs`` is the one entry point: ``neuroflyer eval`` calls it with the nominal robot, and a stress suite
can call it with any list of ``FlightJob`` (other dynamics, other labels) and aggregate the records it returns
(``neuroflyer.apps.report.aggregate``). Each record holds the episode's metrics, its per-step errors, its
latency and throughput, its operation counts and its energy (measured where a meter exists, else estimated).

The batched backends fly their seeds in chunks (the progress bar moves, finished chunks are kept), then
each episode's observations go through a batch-1 timing pass (``timing``). The Lava backends fly one
episode per run; loihi2 adds a profiled power pass per seed (``loihi2``). On several workers no energy meter
is read (it sees every worker) and the timing pass shares the cores with them.

A flight that stops (Ctrl-C, SIGTERM, a diverged simulation, a failed Lava run) first appends what it has,
complete episodes as they are and the interrupted ones marked partial, then re-raises.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuroflyer.apps.report.perf import counts_per_inference, energy, throughput_and_edp
from neuroflyer.apps.report.store import encode
from neuroflyer.envs import EnvConfig
from neuroflyer.netx.loihi2 import Loihi2Options
from neuroflyer.netx.run_config import LavaOptions
from neuroflyer.processes.backends import BATCHED_BACKENDS, SDNN_BACKENDS
from neuroflyer.workers import WorkerPlan, run_units

SERIES = ("position_error_m", "orientation_error_deg", "position_error_xyz_m", "orientation_error_xyz_deg")
"""Per-step fields of the episode record kept in every record (what the figures and trajectories.npz need)."""


@dataclass
class FlightJob:
    """Episodes of one backend on one task under one set of dynamics."""

    backend: str
    """One of ``neuroflyer.processes.backends.BACKENDS``."""
    task: str
    """``undock`` or ``random``."""
    env_cfg: EnvConfig
    """The evaluation settings (``eval_env_config``), dynamics scales included."""
    seeds: list[int]
    """Episode seeds."""
    label: str = ""
    """Names the condition when one backend and task fly under several (e.g. ``mass x1.15``); part of the key."""


@dataclass
class FlightOptions:
    """What every job of a run shares."""

    policy: Path | None = None
    """Torch checkpoint for ``torch`` (None: the shipped one)."""
    net: Path | None = None
    """netx file for the SDNN backends (None: the shipped one)."""
    device: str = "cpu"
    """Torch device of the ``torch`` backend (``cuda`` on an NVIDIA GPU)."""
    chunk: int = 25
    """Seeds flown at once by a batched backend."""
    timing_pass: bool = True
    """Time the batched backends at batch 1 (off: no latency, throughput or measured energy for them)."""
    loihi2: Loihi2Options = field(default_factory=Loihi2Options)
    """Board and power-pass options of the loihi2 backend."""
    steps_per_control: int | None = None
    """K of the SDNN backends (None: the netx file's)."""
    series_episodes: int = 10
    """Episodes per job (its first seeds) whose SDNN synaptic ops are kept per Lava step, for the figure."""
    lava: LavaOptions = field(default_factory=LavaOptions)
    """The Lava backends' run options (input path, SDNN model, watchdog bound; ``netx.run_config.LavaOptions``),
    each flown ``on`` its backend; the emulator takes the input path."""
    measure_energy: bool = True
    """Read an energy meter where one works (off: every energy figure is the estimate)."""


def fly_jobs(
    jobs: list[FlightJob],
    options: FlightOptions,
    log=None,
    done=frozenset(),
    progress: bool = True,
    plan: WorkerPlan | None = None,
):
    """Fly every job's seeds whose key is not in ``done``; return the new records (also appended to ``log``).

    Args:
        jobs: what to fly.
        options: policy, netx file, device and Loihi 2 options.
        log: an ``EpisodeLog`` (or anything with ``append(records)``); None keeps the records in memory only.
        done: ``store.episode_key`` values of episodes already recorded (``--resume``); they are skipped.
        progress: draw a tqdm progress bar on stderr.
        plan: where the units fly (``neuroflyer.workers``; None: here, serially). A unit is one episode of a
            Lava backend or one chunk of a batched backend's seeds (``FlightOptions.chunk``, the same chunks
            as a serial run: the torch actor's float rounding depends on the batch size); records are appended
            in the serial order whatever order the units finish in.

    Raises:
        KeyboardInterrupt, SimulationDiverged, LavaRunError: after appending what had been flown.
    """
    import threading

    from tqdm import tqdm

    # tqdm's default lock is a multiprocessing one, which fixes multiprocessing's start method before Lava
    # sets its own ('fork') and so breaks Lava's import; a thread lock serves one process as well.
    tqdm.set_lock(threading.RLock())
    plan = plan or WorkerPlan()
    if plan.workers > 1 or plan.ray is not None:
        # A package meter measures every worker at once; the energy of one episode is then an estimate.
        options = dataclasses.replace(options, measure_energy=False)
    todo = [
        (job, [s for s in job.seeds if (job.backend, job.task, job.label, int(s)) not in done])
        for job in jobs
    ]
    run = uuid.uuid4().hex  # this call's flights share an actor and meters; another call's do not
    units = [FlightUnit(job, c, options, run) for job, seeds in todo for c in _chunks(job, seeds, options)]
    bar = tqdm(total=sum(len(u.seeds) for u in units), unit="episode", file=sys.stderr, disable=not progress)
    records: list[dict] = []

    def keep(new: list[dict], finished: int = 0) -> None:
        if log is not None:
            log.append(new)
        records.extend(r for r in new if r["complete"])
        bar.update(finished)

    def deliver(index: int, new: list[dict]) -> None:
        keep(new, len(units[index].seeds))
        if index + 1 < len(units):
            bar.set_description(units[index + 1].description)

    bar.set_description(units[0].description if units else "")
    try:
        run_units(fly_unit, units, plan, on_result=deliver)
    except BaseException as exc:
        keep(getattr(exc, "records", []))  # the failed unit's episodes, complete and partial
        raise
    finally:
        bar.close()
    return records


def _chunks(job: FlightJob, seeds: list[int], options: FlightOptions) -> list[list[int]]:
    size = options.chunk if job.backend in BATCHED_BACKENDS else 1
    return [[int(s) for s in seeds[i : i + size]] for i in range(0, len(seeds), size)]


@dataclass
class FlightUnit:
    """One unit of ``fly_jobs``: a chunk of a batched backend's seeds, or one seed of a Lava backend."""

    job: FlightJob
    seeds: list[int]
    options: FlightOptions
    run: str = ""
    """Names the ``fly_jobs`` call (the actor, meters and idle power are found once per call and process)."""

    @property
    def description(self) -> str:
        return f"{self.job.backend} {self.job.task}{' ' + self.job.label if self.job.label else ''}"

    def __str__(self) -> str:
        seeds = f"seed {self.seeds[0]}" if len(self.seeds) == 1 else f"seeds {self.seeds[0]}-{self.seeds[-1]}"
        return f"{self.description} {seeds}"


_flight: tuple[str, _Flight] | None = None
"""This process's flight, kept across the units of one ``fly_jobs`` call (``FlightUnit.run``)."""


def fly_unit(unit: FlightUnit) -> list[dict]:
    """The records of one unit; on failure its exception carries ``records``, those it flew.

    One torch thread, here as on a worker: the torch actor's float rounding depends on its thread count, and
    a run's episodes must not depend on ``--workers``."""
    from neuroflyer.models.threads import torch_threads

    global _flight
    if _flight is None or _flight[0] != unit.run:
        _flight = (unit.run, _Flight(unit.options))
    with torch_threads(1):
        return _flight[1].fly(unit.job, unit.seeds)


class _Flight:
    def __init__(self, options: FlightOptions):
        self.options, self._actor, self._meters, self._idle_w = options, None, {}, {}

    def fly(self, job: FlightJob, seeds: list[int]) -> list[dict]:
        if job.backend in BATCHED_BACKENDS:
            return self._fly_batched(job, seeds)
        return self._fly_lava(job, int(seeds[0]))

    # ------------------------------------------------------------------ batched backends
    def controller(self, backend: str, batch: int, env_cfg: EnvConfig):
        from neuroflyer.processes.backends import make_controller

        if backend == "torch":  # one actor, loaded once, for every flight
            from neuroflyer.models.actor import ActorController

            return ActorController(self.actor(), self.options.device)
        o = self.options
        return make_controller(
            backend, o.net, batch, env_cfg, o.steps_per_control, input_path=o.lava.input_path
        )

    def actor(self):
        if self._actor is None:
            from neuroflyer.models.actor import load_policy
            from neuroflyer.models.shipped import DEFAULT_POLICY

            self._actor = load_policy(self.options.policy or DEFAULT_POLICY).actor
        return self._actor

    def _fly_batched(self, job: FlightJob, seeds: list[int]) -> None:
        from neuroflyer.envs import SimulationDiverged, fly

        controller = self.controller(job.backend, len(seeds), job.env_cfg)
        try:
            episodes = fly(controller, job.env_cfg, seeds)
        except SimulationDiverged as exc:
            exc.records = [episode_record(job, e) for e in exc.episodes]
            raise
        perfs = [{} for _ in episodes]
        if self.options.timing_pass:
            from neuroflyer.apps.report.timing import timing_pass

            meter = self.meter(self.options.device if job.backend == "torch" else "cpu")
            perfs = timing_pass(
                lambda: self.controller(job.backend, 1, job.env_cfg),
                [e.observations for e in episodes],
                meter,
                self.idle_w(meter) if meter is not None else None,
            )
        k = self._k(controller) if job.backend == "emulator" else 1
        records = []
        for episode, perf in zip(episodes, perfs, strict=True):
            perf = dict(perf)
            if perf:
                perf["timing_source"] = "batch-1 timing pass"
            if "latency_ms_per_inference" in perf and job.backend == "emulator":
                perf["ms_per_lava_step"] = perf["latency_ms_per_inference"] / k
            records.append(self._finish(job, episode, perf, k))
        return records

    @staticmethod
    def _k(controller) -> int:
        return int(controller.emulator.meta.codec.steps_per_control)

    # ------------------------------------------------------------------ Lava backends
    def _fly_lava(self, job: FlightJob, seed: int) -> list[dict]:
        from neuroflyer.lava_runtime import LavaInterrupted, LavaRunError
        from neuroflyer.netx.loihi2 import loihi2_session
        from neuroflyer.processes.closed_loop import fly_lava_episodes

        meter = self.meter("cpu") if job.backend == "lava-cpu" else None
        e0, t0 = (meter.read_j() if meter else 0.0), time.perf_counter()
        try:
            with loihi2_session(self.options.loihi2, profile=False):
                episode = fly_lava_episodes(
                    self.options.lava.on(job.backend),
                    self.options.net,
                    job.env_cfg,
                    [seed],
                    steps_per_control=self.options.steps_per_control,
                )[0]
        except (LavaRunError, LavaInterrupted) as exc:
            exc.records = [episode_record(job, e) for e in getattr(exc, "episodes", [])]
            raise
        wall = time.perf_counter() - t0
        t = episode.timing
        k = int(t["steps_per_control"])
        perf = {
            "ms_per_lava_step": float(t["ms_per_lava_step"]),
            "timing_source": "wall time of the Lava run",
        }
        extra = {}
        if meter is not None:
            # Mean package power over the call, times the run's own duration (compile and start-up left out).
            joules = (meter.read_j() - e0) * t["run_s"] / wall
            static = self.idle_w(meter) * t["run_s"]
            per = k / t["lava_steps"]
            perf.update(
                energy_source="measured:rapl",
                energy_j_per_inference=joules * per,
                dynamic_energy_j_per_inference=(joules - static) * per,
                static_energy_j_per_inference=static * per,
            )
        if job.backend == "loihi2" and self.options.loihi2.power_steps > 0:
            extra["loihi2"] = self._power_pass(job, seed, k)
            chip_us = extra["loihi2"].get("chip_us_per_step")
            if chip_us is not None:
                perf.update(ms_per_lava_step=chip_us * 1e-3, timing_source="Loihi2ExecutionTime (power pass)")
            from neuroflyer.netx.loihi2 import measured_energy

            perf.update(measured_energy(extra["loihi2"], k) or {})
        perf["latency_ms_per_inference"] = perf["ms_per_lava_step"] * k
        return [self._finish(job, episode, perf, k, extra)]

    def meter(self, device: str):
        """The energy meter for ``device`` (None where there is none), found once per run."""
        if not self.options.measure_energy:
            return None
        if device not in self._meters:
            from neuroflyer.apps.report.meters import find_meter

            self._meters[device] = find_meter(device)
        return self._meters[device]

    def idle_w(self, meter) -> float:
        """The meter's idle power, measured once per run (half a second of sleep)."""
        if meter.name not in self._idle_w:
            from neuroflyer.apps.report.meters import idle_power_w

            self._idle_w[meter.name] = idle_power_w(meter)
        return self._idle_w[meter.name]

    def _power_pass(self, job: FlightJob, seed: int, k: int) -> dict:
        from neuroflyer.netx.loihi2 import loihi2_session
        from neuroflyer.processes.closed_loop import fly_lava_episodes

        length = self.options.loihi2.power_episode_length(k)
        env_cfg = dataclasses.replace(job.env_cfg, episode_length=length)
        with loihi2_session(self.options.loihi2, profile=True):
            episode = fly_lava_episodes(
                self.options.lava.on("loihi2"),
                self.options.net,
                env_cfg,
                [seed],
                steps_per_control=self.options.steps_per_control,
            )[0]
        return {**episode.timing.get("loihi2", {}), "power_pass_lava_steps": length * k}

    # ------------------------------------------------------------------ one record
    def _finish(self, job: FlightJob, episode, perf: dict, k: int, extra: dict | None = None) -> dict:
        from neuroflyer.apps.report.activity import ann_counts, sdnn_activity

        activity: dict = {}
        if job.backend in SDNN_BACKENDS:
            per_step = episode.seed in job.seeds[: self.options.series_episodes]
            activity = sdnn_activity(self.options.net, episode.observations, episode.actions, k, per_step)
        elif job.backend == "torch":
            activity = ann_counts(self.actor())
        perf = {**perf, **counts_per_inference(job.backend, activity, k)}
        perf.update(energy(job.backend, perf, activity, k))
        perf.update(throughput_and_edp(perf, k if job.backend in SDNN_BACKENDS else None))
        series = activity.pop("synops_per_lava_step_series", None)
        record = episode_record(job, episode, perf, activity, {**(extra or {})})
        if series is not None:
            record["series"]["synops_per_lava_step"] = encode(series.astype(np.int32))
        return record


def episode_record(job: FlightJob, episode, perf: dict | None = None, activity=None, extra=None) -> dict:
    """The JSON record of one episode (``complete`` false for one cut short; its metrics are not aggregated)."""
    steps = episode.steps
    cfg = job.env_cfg
    record = {
        "backend": job.backend,
        "task": job.task,
        "label": job.label,
        "seed": int(episode.seed),
        "complete": not episode.partial,
        "env": {
            "mass_scale": cfg.mass_scale,
            "inertia_scale": cfg.inertia_scale,
            "thrust_scale": cfg.thrust_scale,
            "episode_length": cfg.episode_length,
            "control_dt": cfg.control_dt,
        },
        "summary": episode.summary() if len(steps) else {"control_steps": 0},
        "perf": perf or {},
        "activity": activity or {},
        "timing": episode.timing,
        "counts": episode.counts,
        "final": {
            "qpos": steps["qpos"][-1] if len(steps) else None,
            "goal_pos": steps["goal_pos"][-1] if len(steps) else None,
            "goal_quat": steps["goal_quat"][-1] if len(steps) else None,
        },
        "series": {name: encode(steps[name]) for name in SERIES},
        **(extra or {}),
    }
    return record
