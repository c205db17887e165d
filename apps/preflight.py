"""``neuroflyer preflight``: the first command to run on a new board, in stages that stop at the first failure.

1. ``--peer DIR``: lava-dl's own PilotNet SDNN ground truth through the backend, as lava-dl's hardware test
   feeds it (``act0.npy`` into the first layer with ``skip_layers=1``; on Loihi 2 through the adapters):
   every output integer must equal ``output.npy``. Skipped without ``--peer``.
2. The netx file (default: the shipped SDNN) open loop: the host messages recorded from one emulator flight
   are fed into the backend's network, whose output must equal the emulator's at every Lava step.
3. One closed-loop undock on the backend: every action must equal the emulator's.
4. A short timing pass without profilers, then on Loihi 2 a power pass with ``Loihi2Power`` and
   ``Loihi2ExecutionTime``: ``avg_time_per_step x steps`` must not exceed the run's measured time (a reading
   per bin of several steps instead of per step would). On ``lava-cpu`` there is no profiler: the timing part
   only, the per-step wall time against an independent clock around the run.

Each stage prints ``pass`` or ``FAIL`` with its numbers. Exit status 0 when every stage ran and passed, 1 at
the first failure, 2 for an unusable input.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from neuroflyer.apps import bounds
from neuroflyer.apps.lava_args import (
    add_backend_arg,
    add_board_args,
    add_run_args,
    board_from_args,
    lava_options,
)

PEER_FILES = ("network.net", "act0.npy", "output.npy")
"""lava-dl's ``tests/lava/lib/dl/netx/gts/pilotnet_sdnn`` files stage 1 reads."""


class StageFailed(Exception):
    """A stage's check did not hold; the message carries its numbers."""


def configure(parser: argparse.ArgumentParser) -> None:
    add_backend_arg(parser, "the backend under test (default loihi2)", default="loihi2")
    parser.add_argument("--peer", type=Path, default=None, help="lava-dl's PilotNet SDNN test data (stage 1)")
    parser.add_argument("--net", type=Path, default=None, help="netx file of stages 2-4 (default: shipped)")
    parser.add_argument(
        "--steps", type=bounds.CONTROL_STEPS, default=60, help="control steps of stages 2 and 3 (default 60)"
    )
    parser.add_argument(
        "--power-steps",
        type=bounds.LAVA_STEPS,
        default=2000,
        help="Lava steps of stage 4's passes (default 2000)",
    )
    parser.add_argument("--seed", type=bounds.SEED, default=0, help="episode seed")
    add_run_args(parser)
    add_board_args(parser)


def run(args: argparse.Namespace) -> int:
    from neuroflyer.errors import NeuroflyerError
    from neuroflyer.netx.loihi2 import apply_host, loihi2_session
    from neuroflyer.processes.closed_loop import load_checked

    if args.steps < 1 or args.power_steps < 1:
        raise NeuroflyerError("--steps and --power-steps must be at least 1")
    options = board_from_args(args, [args.backend])
    args.lava = lava_options(args, [args.backend])
    if args.peer is not None:
        missing = [f for f in PEER_FILES if not (args.peer / f).is_file()]
        if missing:
            raise NeuroflyerError(
                f"--peer {args.peer} lacks {', '.join(missing)} (lava-dl's pilotnet_sdnn data)"
            )
        args.peer_data = peer_data(args.peer)
    args.net, _ = load_checked(args.net)
    if args.backend == "loihi2":
        apply_host(options)
    stages = [("PilotNet ground truth", stage_ground_truth), ("open loop", stage_open_loop)]
    stages += [("closed loop", stage_closed_loop), ("timing and power", stage_timing)]
    for i, (name, stage) in enumerate(stages, 1):
        try:
            with loihi2_session(options, profile=False):
                line = stage(args, options)
        except StageFailed as exc:
            print(f"stage {i} ({name}) on {args.backend}: FAIL: {exc}")
            return 1
        print(f"stage {i} ({name}) on {args.backend}: {line}")
    return 0


def peer_data(peer: Path) -> tuple[np.ndarray, np.ndarray]:
    """``act0.npy`` and ``output.npy``, checked, with ``network.net`` opened and read as a netx file.

    Raises:
        NeuroflyerError: a file that is no NumPy array of finite real numbers (a pickle or an object array is
            never loaded), an ``output.npy`` without a step axis, a ``network.net`` that is no netx file.
    """
    from neuroflyer.errors import NeuroflyerError
    from neuroflyer.netx.network import has_delta_input

    arrays = []
    for name, least_dims in (("act0.npy", 1), ("output.npy", 1)):
        path = peer / name
        try:
            array = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise NeuroflyerError(f"--peer {path} is not a NumPy array (.npy) file: {first}") from None
        if not isinstance(array, np.ndarray):  # an .npz archive under the name
            array.close()
            raise NeuroflyerError(f"--peer {path} is a NumPy archive (.npz), not one array (.npy)")
        if array.dtype.kind not in "iuf":
            raise NeuroflyerError(f"--peer {path} holds {array.dtype} values; expected integers or floats")
        if array.ndim < least_dims or array.size == 0:
            raise NeuroflyerError(f"--peer {path} has shape {array.shape}; expected (..., steps) values")
        if not np.isfinite(array).all():
            raise NeuroflyerError(f"--peer {path} holds NaN or infinite values")
        arrays.append(array)
    has_delta_input(peer / "network.net")  # NetxError (a NeuroflyerError) for a damaged or foreign file
    return arrays[0], arrays[1]


def _largest(a, b) -> int:
    return int(np.abs(np.asarray(a, np.int64) - np.asarray(b, np.int64)).max())


def stage_ground_truth(args, options) -> str:
    from neuroflyer.netx.lava_run import run_netx

    if args.peer is None:
        return "skipped (no --peer: give lava-dl's pilotnet_sdnn ground truth folder)"
    data, expect = args.peer_data
    steps = expect.shape[-1]
    out = run_netx(args.peer / "network.net", data, steps, skip_layers=1, backend=args.backend).outputs
    if out.shape != expect.shape:
        raise StageFailed(f"output {out.shape}, {args.peer / 'output.npy'} has {expect.shape}")
    diff = _largest(out, expect)
    first = np.flatnonzero(np.any(out.reshape(-1, steps) != expect.reshape(-1, steps), axis=0))
    numbers = f"{steps} steps of act0.npy (skip_layers=1), largest |output - output.npy| {diff} integer units"
    if diff:
        raise StageFailed(f"{numbers}, first at step {int(first[0]) + 1}")
    return f"pass: {numbers}"


def _emulator_flight(args, length: int, task: str = "undock"):
    from neuroflyer.envs import eval_env_config, fly
    from neuroflyer.netx.emulator_controller import EmulatorController

    cfg = dataclasses.replace(eval_env_config(task), episode_length=length)
    ctl = EmulatorController.from_file(args.net, 1, input_path=args.input_path)
    ctl.trace = []
    return cfg, fly(ctl, cfg, [args.seed])[0], ctl


def stage_open_loop(args, options) -> str:
    from neuroflyer.netx.lava_run import run_netx

    if args.input_path != "host":
        return "skipped (--input-path netx: the host's messages are not recorded)"
    _, _, ctl = _emulator_flight(args, args.steps)
    messages = np.concatenate([m for m, _ in ctl.trace])  # (T, 12): what the host sent at each Lava step
    expect = np.concatenate([y for _, y in ctl.trace])  # (T, 6): the emulator's output at each Lava step
    steps = len(messages)
    out = run_netx(args.net, messages.T, steps, skip_layers=1, backend=args.backend).outputs.T
    diff = _largest(out, expect)
    bad = np.flatnonzero(np.any(out != expect, axis=1))
    numbers = (
        f"{steps} Lava steps of recorded host messages, largest |backend - emulator| {diff} integer units"
    )
    if diff:
        raise StageFailed(f"{numbers}, first at Lava step {int(bad[0]) + 1}")
    return f"pass: {numbers}"


def stage_closed_loop(args, options) -> str:
    from neuroflyer.processes.closed_loop import fly_lava_episodes

    cfg, ref, _ = _emulator_flight(args, args.steps)
    lava = fly_lava_episodes(args.lava, args.net, cfg, [args.seed])[0]
    diff = float(np.abs(lava.actions - ref.actions).max())
    bad = np.flatnonzero(np.any(lava.actions != ref.actions, axis=1))
    numbers = (
        f"undock seed {args.seed}, {len(lava.actions)} control steps, largest |action - emulator's| {diff:.3g}; "
        f"final error {100 * lava.final_position_m:.3f} cm (emulator {100 * ref.final_position_m:.3f} cm)"
    )
    if bad.size:
        raise StageFailed(f"{numbers}, first at control step {int(bad[0])}")
    return f"pass: {numbers}"


def stage_timing(args, options) -> str:
    from neuroflyer.netx.loihi2 import loihi2_session
    from neuroflyer.netx.validate import load_astrobee_sdnn
    from neuroflyer.processes.closed_loop import fly_lava_episodes

    meta = load_astrobee_sdnn(args.net)[1]
    length = max(-(-args.power_steps // meta.codec.steps_per_control), 1)
    cfg, _, _ = _emulator_flight(args, 1)
    cfg = dataclasses.replace(cfg, episode_length=length)
    t0 = time.perf_counter()
    episode = fly_lava_episodes(args.lava, args.net, cfg, [args.seed])[0]
    wall = time.perf_counter() - t0
    t = episode.timing
    steps, run_s, per_step_ms = t["lava_steps"], t["run_s"], t["ms_per_lava_step"]
    if not 0 < per_step_ms * steps * 1e-3 <= wall:
        raise StageFailed(
            f"{steps} steps x {per_step_ms:.4f} ms = {per_step_ms * steps * 1e-3:.3f} s against a run of "
            f"{run_s:.3f} s inside {wall:.3f} s of wall time"
        )
    timing = (
        f"timing pass {steps} Lava steps x {per_step_ms:.4f} ms = {run_s:.3f} s, within the {wall:.3f} s the call "
        f"took (compile, start-up and replay included)"
    )
    if args.backend != "loihi2":
        return f"pass: {timing}; no power pass on lava-cpu (no profiler: the timing part only)"
    with loihi2_session(options, profile=True):
        power = fly_lava_episodes(args.lava, args.net, cfg, [args.seed])[0]
    figures, p = power.timing.get("loihi2", {}), power.timing
    avg_us = figures.get("chip_us_per_step")
    if avg_us is None or figures.get("total_power_w") is None:
        raise StageFailed(f"the profilers returned no avg_time_per_step or power: {sorted(figures)}")
    chip_s = avg_us * 1e-6 * p["lava_steps"]
    bins = -(-p["lava_steps"] // 1024)
    line = (
        f"avg_time_per_step {avg_us:.2f} us x {p['lava_steps']} steps = {chip_s:.3f} s against the measured run "
        f"time {p['run_s']:.3f} s; {figures['total_power_w']:.3f} W with the idle chips subtracted"
    )
    if chip_s > p["run_s"] * 1.05:
        per_bin = f" (it reads as per bin of {bins} steps)" if chip_s / bins <= p["run_s"] * 1.05 else ""
        raise StageFailed(f"{line}: more chip time than the run took{per_bin}")
    return f"pass: {timing}; power pass {line}"
