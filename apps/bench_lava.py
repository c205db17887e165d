"""``neuroflyer bench lava``: wall time per Lava time step of the closed-loop graph, with each SDNN model, against
Lava's own floor and the emulator.

Each Lava figure is the whole closed-loop graph (environment with MuJoCo, quantize, the SDNN, dequantize) run
for one episode on the CPU, compile and process start-up excluded, best of ``--repeats``. It is measured with
both models of the SDNN process in the same run, their repeats interleaved (``--sdnn-model``,
``netx.run_config.SDNN_MODELS``): ``one-process`` (the whole network in one process: four processes in all) and
``netx`` (netx's blocks, one process per Dense and per neuron layer). The floor is a ring of four trivial
Python processes passing a 12-vector (``neuroflyer.processes.ring``), as many Lava steps, best of as many
repeats; beside it a ring of as many processes as the netx graph has, the floor under that graph. Printed
ratios, all measured in the run: one-process / netx graph, one-process / the ring of four, and the floor's own
ratio, ring of four / the netx graph's ring (no four-process graph can beat it on the machine at the time).

In the same run the emulator flies the same episode (``fly``), and its time per Lava step is reported twice: the
network alone, replaying the episode's quantized observations, and the whole emulator closed loop divided by
its Lava steps. The actions of the graphs and of the emulator closed loop are compared; the exit status is 1
unless all are identical. On ``loihi2`` only the netx graph runs (the chip's), and no ratio is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

from neuroflyer.apps import bounds
from neuroflyer.apps.lava_args import (
    add_backend_arg,
    add_board_args,
    add_run_args,
    board_from_args,
    lava_options,
)
from neuroflyer.envs.config import TASKS
from neuroflyer.netx.sigma_delta import add_argument as add_sigma_delta_argument

RING_SIZE = 4
"""Processes of the floor's ring: as many as the design card's graph (environment, quantize, SDNN, dequantize)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--net", type=Path, default=None, help="netx file (default: the shipped SDNN)")
    parser.add_argument("--task", choices=TASKS, default="undock")
    parser.add_argument("--seed", type=bounds.SEED, default=0)
    parser.add_argument(
        "--steps", type=bounds.CONTROL_STEPS, default=200, help="control steps of the episode (default 200)"
    )
    parser.add_argument(
        "--repeats", type=bounds.REPEATS, default=3, help="Lava episodes per graph; the best is reported"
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
    from neuroflyer.netx.run_config import NETX_MODELS, ONE_PROCESS
    from neuroflyer.processes.closed_loop import fly_lava_episodes, load_flown

    options = board_from_args(args, [args.backend])
    run_options = lava_options(args, [args.backend])
    bound = run_options.stall_s
    flown_file = load_flown(args.net)
    path, meta = flown_file.path, flown_file.meta
    cfg = dataclasses.replace(eval_env_config(args.task), episode_length=args.steps)
    k = meta.codec.steps_per_control
    on_chip = args.backend == "loihi2"
    models = (NETX_MODELS,) if on_chip else (ONE_PROCESS, NETX_MODELS)
    if on_chip:
        apply_host(options)
    flown: dict[str, list] = {m: [] for m in models}
    n_netx = netx_graph_processes(path, args.input_path)
    ring: dict[int, list[float]] = {RING_SIZE: [], n_netx: []}
    with loihi2_session(options, profile=False):  # a timing pass
        for _ in range(max(args.repeats, 1)):  # interleaved, so that a slow spell of the machine hits all
            for model in models:
                lava = dataclasses.replace(run_options, sdnn_model=model)
                episode = fly_lava_episodes(lava, flown_file, cfg, [args.seed])[0]
                flown[model].append(episode)
            if not on_chip:
                for size, times in ring.items():
                    times.append(ring_ms_per_step(size, episode.timing["lava_steps"], bound))
    best = {m: min(e, key=lambda e: e.timing["ms_per_lava_step"]) for m, e in flown.items()}

    controller = EmulatorController.from_file(path, sigma_delta=args.sigma_delta, input_path=args.input_path)
    t0 = time.perf_counter()
    ref = fly(controller, cfg, [args.seed])[0]
    emu_loop_ms = 1e3 * (time.perf_counter() - t0) / (k * args.steps)
    # The network alone, on the quantized observations into its Input block.
    emu = EmulatorController.from_file(path, sigma_delta=args.sigma_delta, input_path="netx").emulator
    x_int, _ = meta.codec.quantize(ref.observations)
    emu.reset()
    t0 = time.perf_counter()
    for x in x_int:
        for _ in range(k):
            emu.step(x[None])
    emu_net_ms = 1e3 * (time.perf_counter() - t0) / (k * args.steps)

    t = best[models[0]].timing
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(
        f"{path.name}: {args.task} seed {args.seed}, {args.steps} control steps x K={k} = {t['lava_steps']} steps; "
        f"{args.input_path} input; load average {load} on {os.cpu_count()} cores"
    )
    what = {
        ONE_PROCESS: "SDNN one-process (env + quantize + SDNN + dequantize: 4 processes)",
        NETX_MODELS: f"SDNN netx (env + quantize + netx's blocks, a process per Dense and neuron layer + dequantize: "
        f"{n_netx} processes)",
    }
    for model in models:
        e, times = best[model], [f"{e.timing['ms_per_lava_step']:.3f}" for e in flown[model]]
        print(
            f"{args.backend} graph, {what[model]}: {e.timing['ms_per_lava_step']:.3f} ms per Lava step "
            f"(best of {len(times)}: {', '.join(times)}); compile {e.timing['compile_s']:.2f} s, start-up "
            f"{e.timing['startup_s']:.2f} s"
        )
    if not on_chip:
        one, netx = (best[m].timing["ms_per_lava_step"] for m in (ONE_PROCESS, NETX_MODELS))
        for size, times in ring.items():
            print(
                f"ring of {size} trivial Python processes passing a 12-vector (Lava's floor for {size}): "
                f"{min(times):.3f} ms per Lava step (best of {len(times)}: {', '.join(f'{r:.3f}' for r in times)})"
            )
        floor, floor_netx = min(ring[RING_SIZE]), min(ring[n_netx])
        print(
            f"one-process / netx graph: {one / netx:.2f}; one-process / ring of {RING_SIZE}: {one / floor:.2f}; "
            f"the floor's own ratio, ring of {RING_SIZE} / ring of {n_netx}: {floor / floor_netx:.2f} (no graph of "
            f"{RING_SIZE} processes beats it against the netx graph)"
        )
    print(
        f"emulator, batch 1: {emu_net_ms:.4f} ms per Lava step (network only), {emu_loop_ms:.4f} ms per Lava "
        f"step of its closed loop (with MuJoCo); Lava ({models[0]}) / emulator network: "
        f"{t['ms_per_lava_step'] / emu_net_ms:.0f}x"
    )
    print(
        f"SigmaDelta model {args.sigma_delta}; values beyond 16-bit messages / 24-bit states: "
        f"{best[models[0]].counts['limit_violations']} in Lava, {ref.counts['limit_violations']} in the emulator"
    )
    same_graphs = all(
        np.array_equal(a.actions, b.actions)
        for e in flown.values()
        for a, b in zip(e, flown[models[0]], strict=True)
    )
    same_emulator = all(np.array_equal(e.actions, ref.actions) for es in flown.values() for e in es)
    if len(models) > 1:
        print(f"actions of the one-process and netx graphs identical: {'yes' if same_graphs else 'NO'}")
    print(f"actions identical to the emulator closed loop: {'yes' if same_emulator else 'NO'}")
    return 0 if same_graphs and same_emulator else 1


def netx_graph_processes(path: Path, input_path: str) -> int:
    """Model processes of the closed loop with netx's blocks: environment, quantize and dequantize, and per block
    of the file a Dense and a neuron process (the Input block, kept on the ``netx`` input path, a neuron only)."""
    from neuroflyer.netx.network import DELTA, load_network
    from neuroflyer.netx.run_config import HOST_INPUT

    layers = load_network(path, first_layer=1 if input_path == HOST_INPUT else 0).layers
    return 3 + sum(1 if layer.neuron == DELTA else 2 for layer in layers)


def ring_ms_per_step(size: int, steps: int, stall: float | None = None) -> float:
    """Wall ms per Lava step of a ring of ``size`` ``RingNode`` processes run for ``steps`` steps (compile and
    start-up excluded, as the closed loop's figure)."""
    from neuroflyer.lava_runtime import run_graph
    from neuroflyer.netx.run_config import sim_config
    from neuroflyer.processes.ring.process import RingNode

    nodes = [RingNode(shape=(12,), leader=i == 0) for i in range(size)]
    for a, b in zip(nodes, nodes[1:] + nodes[:1], strict=True):
        a.out.connect(b.inp)
    _, timing = run_graph(nodes[0], sim_config(), steps, lambda: None, stall_s=stall)
    return timing["ms_per_lava_step"]
