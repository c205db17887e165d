"""``neuroflyer bench lava``: wall time per Lava time step of the closed-loop graph, next to the emulator's.

The Lava figure is the whole four-process graph (environment with MuJoCo, quantize, the netx SDNN, dequantize)
run for one episode on the CPU, compile and process start-up excluded. In the same run the emulator flies the
same episode (``fly``), and its time per Lava step is reported twice: the network alone, replaying the
episode's quantized observations, and the whole emulator closed loop divided by its Lava steps. The actions of
the two closed loops are compared as well; they must be identical.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from neuroflyer.apps import bounds
from neuroflyer.apps.lava_args import add_backend_arg, add_board_args, add_run_args, board_from_args, stall_s
from neuroflyer.envs.config import TASKS
from neuroflyer.netx.sigma_delta import add_argument as add_sigma_delta_argument


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--net", type=Path, default=None, help="netx file (default: the shipped SDNN)")
    parser.add_argument("--task", choices=TASKS, default="undock")
    parser.add_argument("--seed", type=bounds.SEED, default=0)
    parser.add_argument(
        "--steps", type=bounds.CONTROL_STEPS, default=200, help="control steps of the episode (default 200)"
    )
    parser.add_argument(
        "--repeats", type=bounds.REPEATS, default=3, help="Lava episodes; the best is reported"
    )
    add_backend_arg(parser, "Lava backend (default lava-cpu)")
    add_sigma_delta_argument(parser)
    add_run_args(parser)
    add_board_args(parser)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from neuroflyer.envs import eval_env_config, fly
    from neuroflyer.netx.emulator_controller import EmulatorController
    from neuroflyer.netx.loihi2 import apply_host, loihi2_session
    from neuroflyer.processes.closed_loop import fly_lava_episodes, load_checked

    options = board_from_args(args, [args.backend])
    bound = stall_s(args)
    path, meta = load_checked(args.net)
    cfg = dataclasses.replace(eval_env_config(args.task), episode_length=args.steps)
    k = meta.codec.steps_per_control
    if args.backend == "loihi2":
        apply_host(options)
    with loihi2_session(options, profile=False):  # a timing pass
        lava = [
            fly_lava_episodes(
                args.backend,
                path,
                cfg,
                [args.seed],
                sigma_delta=args.sigma_delta,
                input_path=args.input_path,
                stall_s=bound,
            )[0]
            for _ in range(max(args.repeats, 1))
        ]
    best = min(lava, key=lambda e: e.timing["ms_per_lava_step"])

    controller = EmulatorController.from_file(path, sigma_delta=args.sigma_delta, input_path=args.input_path)
    t0 = time.perf_counter()
    ref = fly(controller, cfg, [args.seed])[0]
    # The network alone, on the quantized observations into its Input block.
    emu = EmulatorController.from_file(path, sigma_delta=args.sigma_delta, input_path="netx").emulator
    emu_loop_ms = 1e3 * (time.perf_counter() - t0) / (k * args.steps)
    x_int, _ = meta.codec.quantize(ref.observations)
    emu.reset()
    t0 = time.perf_counter()
    for x in x_int:
        for _ in range(k):
            emu.step(x[None])
    emu_net_ms = 1e3 * (time.perf_counter() - t0) / (k * args.steps)

    t = best.timing
    same = all(np.array_equal(e.actions, ref.actions) for e in lava)
    print(
        f"{path.name}: {args.task} seed {args.seed}, {args.steps} control steps x K={k} = {t['lava_steps']} steps"
    )
    print(
        f"{args.backend} graph (env + quantize + SDNN + dequantize, {args.input_path} input): "
        f"{t['ms_per_lava_step']:.3f} ms per Lava step "
        f"(best of {len(lava)}: " + ", ".join(f"{e.timing['ms_per_lava_step']:.3f}" for e in lava) + "); "
        f"compile {t['compile_s']:.2f} s, start-up {t['startup_s']:.2f} s"
    )
    print(
        f"emulator, batch 1: {emu_net_ms:.4f} ms per Lava step (network only), {emu_loop_ms:.4f} ms per Lava "
        f"step of its closed loop (with MuJoCo); Lava / emulator network: {t['ms_per_lava_step'] / emu_net_ms:.0f}x"
    )
    print(
        f"SigmaDelta model {args.sigma_delta}; values beyond 16-bit messages / 24-bit states: "
        f"{best.counts['limit_violations']} in Lava, {ref.counts['limit_violations']} in the emulator"
    )
    print(f"actions identical to the emulator closed loop: {'yes' if same else 'NO'}")
    return 0 if same else 1
