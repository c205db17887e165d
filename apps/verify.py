"""``neuroflyer verify``: the emulator and the one-process SDNN against netx in Lava, and all against a peer's
ground truth.

The one-process SDNN is the SDNN process's CPU model (``neuroflyer.processes.sdnn``, ``--sdnn-model
one-process``) run in Lava; netx in Lava is netx's own blocks on lava's CPU models (``--sdnn-model netx``, the
reference). Two modes:

- ``neuroflyer verify FILE [--steps N --seed S]``: one generated input sequence through the emulator, the
  one-process SDNN and netx in Lava; they must agree to the last integer.
- ``neuroflyer verify FILE --input X.npy [--expect Y.npy] [--skip-layers 1]``: a peer's input, in lava-dl's
  layout (the input's neuron shape, then time; it cycles if shorter than the run), run for as many steps as
  ``Y.npy`` has (the output's shape, then time). ``--skip-layers 1`` drops the Input block and feeds the first
  layer ``X`` as graded spikes, as lava-dl's Loihi 2 test does with ``act0.npy``. It prints the largest integer
  difference in Lava and in the emulator. The emulator models Input, Dense, SigmaDelta and Sigma layers; on a
  file with layers it does not model (PilotNet's convolutions) it runs the Dense layers after them, fed with
  the messages Lava's last unmodelled layer sent, and says so; so does the one-process SDNN (an ``Sdnn`` of
  those layers, fed the same messages). On ``loihi2`` the one-process SDNN, a CPU model, is not run, nor the
  emulator where it would need a layer read back from the chip.

Exit status 0 when every difference is 0, 1 otherwise, 2 for an unusable file or input.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from neuroflyer.apps import bounds
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.sigma_delta import add_argument as add_sigma_delta_argument

RANDOM_INPUT_LIMIT = 256
"""Random inputs of files without metadata stay in slayer's 8-bit input range [-256, 254] (x * 64)."""
MODELLED = ("input", "dense", "flatten")
"""File layer types the emulator models (a flatten is a reshape)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="netx SDNN file (.net)")
    parser.add_argument(
        "--steps", type=bounds.LAVA_STEPS, default=500, help="Lava time steps of a generated input (500)"
    )
    parser.add_argument("--seed", type=bounds.SEED, default=0, help="seed of the generated input sequence")
    parser.add_argument("--input", type=Path, default=None, help="a peer's input .npy (shape..., time)")
    parser.add_argument("--expect", type=Path, default=None, help="its expected output .npy (shape..., time)")
    parser.add_argument(
        "--skip-layers",
        type=bounds.LAYERS,
        default=0,
        help="netx layers to skip, as netx's skip_layers (with --input)",
    )
    add_sigma_delta_argument(parser)
    from neuroflyer.apps.lava_args import add_backend_arg, add_board_args

    add_backend_arg(
        parser, "where netx runs (loihi2: a peer's --input with --skip-layers 1, as lava-dl's hardware test)"
    )

    add_board_args(parser)


def input_sequence(path: Path, steps: int, seed: int) -> tuple[np.ndarray, str]:
    """The integer inputs (steps, n_in) for ``path``, and a line saying what they are."""
    from neuroflyer.netx.validate import check_environment, load_any

    net, meta = load_any(path)  # the check every backend makes, before torch is imported
    from neuroflyer.netx.synthetic import episode_observations

    rng = np.random.default_rng(seed)
    if meta is not None:
        check_environment(meta, path)  # the synthetic observations are the environment's
        k = meta.codec.steps_per_control
        n_ctrl = -(-steps // k)
        length = max(n_ctrl // 2, 1)
        obs = episode_observations(
            -(-n_ctrl // length), length, seed=seed, limit=min(4.0, meta.codec.obs_limit)
        )
        x, _ = meta.codec.quantize(np.repeat(obs[:n_ctrl], k, axis=0)[:steps])
        return x, f"synthetic observations held {k} steps each, quantized with the file's metadata"
    if net.input_is_delta:
        walk = np.cumsum(rng.integers(-24, 25, size=(steps, net.n_in)), axis=0)
        x = np.clip(walk, -RANDOM_INPUT_LIMIT, RANDOM_INPUT_LIMIT - 2)
        return x, f"seeded random walk of input ints within [-{RANDOM_INPUT_LIMIT}, {RANDOM_INPUT_LIMIT - 2}]"
    spikes = rng.integers(-(1 << 14), 1 << 14, size=(steps, net.n_in)) * (rng.random((steps, net.n_in)) < 0.3)
    return spikes, "seeded sparse random graded spikes within 16 bits into the first Dense"


def run(args: argparse.Namespace) -> int:
    from neuroflyer.apps.lava_args import board_from_args
    from neuroflyer.netx.loihi2 import apply_host, loihi2_session
    from neuroflyer.paths import check_input_file

    # A NetxError here, before Lava starts, is printed by the CLI as one line with exit status 2.
    options = board_from_args(args, [args.backend])
    check_input_file(args.file, "netx file")
    if args.input is None:
        if args.expect is not None or args.skip_layers:
            raise NetxError("--expect and --skip-layers need --input")
        if args.backend == "loihi2":
            raise NetxError(
                "verify --backend loihi2 takes a peer's --input with --skip-layers 1; for a converted actor, "
                "run neuroflyer preflight --backend loihi2"
            )
        return _run_generated(args)
    if args.backend == "loihi2":
        if not args.skip_layers:
            raise NetxError("on Loihi 2 the host encodes: give --skip-layers 1 and the delta-encoded --input")
        apply_host(options)
    with loihi2_session(options, profile=False):
        return _run_peer(args)


def _run_generated(args: argparse.Namespace) -> int:
    if args.steps < 1:
        raise NetxError(f"--steps must be >= 1, got {args.steps}")
    x, what = input_sequence(args.file, args.steps, args.seed)  # the file checked before Lava is imported
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.lava_run import run_in_lava
    from neuroflyer.processes.sdnn_run import run_sdnn

    emulated = Emulator.from_file(args.file, sigma_delta=args.sigma_delta).run(x)
    lava = run_in_lava(args.file, x, sigma_delta=args.sigma_delta)
    one = run_sdnn(args.file, x, sigma_delta=args.sigma_delta)
    diff, diff_one = _largest(emulated, lava.outputs), _largest(one, lava.outputs)
    print(f"{args.file}: {args.steps} steps, {what}; SigmaDelta model {args.sigma_delta}")
    print(f"output range [{lava.outputs.min()}, {lava.outputs.max()}] (integer units)")
    print(f"largest |emulator - Lava| difference: {diff} integer units")
    print(f"one-process SDNN: largest |one-process - Lava| difference: {diff_one} integer units")
    return 0 if diff == diff_one == 0 else 1


def _run_peer(args: argparse.Namespace) -> int:
    from neuroflyer.netx.lava_run import run_netx
    from neuroflyer.netx.network import layer_types
    from neuroflyer.paths import check_input_file

    data = _load(check_input_file(args.input, "--input"), "--input")
    expect = None if args.expect is None else _load(check_input_file(args.expect, "--expect"), "--expect")
    if expect is not None and expect.ndim < 1:
        raise NetxError("--expect must have a time axis (the output's shape, then time)")
    steps = expect.shape[-1] if expect is not None else data.shape[-1]
    types = layer_types(args.file)
    if not 0 <= args.skip_layers < len(types):
        raise NetxError(f"--skip-layers {args.skip_layers}: {args.file} has {len(types)} layers")
    plan = _emulator_plan(types, args.skip_layers)
    on_chip = args.backend == "loihi2"
    lava = run_netx(
        args.file,
        data,
        steps,
        args.sigma_delta,
        skip_layers=args.skip_layers,
        probe_block=None if on_chip else plan.probe_block,
        backend=args.backend,
    )
    into = (
        "the first layer, as graded spikes" if args.skip_layers or types[0] != "input" else "the Delta layer"
    )
    print(
        f"{args.file}: {steps} steps of {args.input} {data.shape} into {into} "
        f"(skip_layers={args.skip_layers}); SigmaDelta model {args.sigma_delta}"
    )
    diffs = []
    if expect is not None:
        if expect.shape[:-1] != lava.outputs.shape[:-1]:
            raise NetxError(
                f"--expect has shape {expect.shape}; the output is {lava.outputs.shape[:-1]} per step"
            )
        diffs.append(_largest(lava.outputs, expect))
        print(f"Lava: largest |Lava - expected| difference: {diffs[-1]} integer units")
    if on_chip and plan.probe_block is not None:
        print(f"emulator: not run ({plan.what.split(';')[0]}, and no layer is read back from the chip)")
        return 0 if max(diffs, default=0) == 0 else 1
    x = _emulator_input(plan, data, steps, lava)
    emulated = _emulate(args, plan, x, lava)
    diffs.append(_largest(emulated, lava.outputs))
    print(f"emulator: {plan.what}; largest |emulator - Lava| difference: {diffs[-1]} integer units")
    if expect is not None:
        diffs.append(_largest(emulated, expect))
        print(f"emulator: largest |emulator - expected| difference: {diffs[-1]} integer units")
    if not on_chip:
        from neuroflyer.processes.sdnn_run import run_sdnn

        one = run_sdnn(args.file, x, plan.first_layer, args.sigma_delta).T.reshape(lava.outputs.shape)
        diffs.append(_largest(one, lava.outputs))
        print(
            f"one-process SDNN: the same layers; largest |one-process - Lava| difference: {diffs[-1]} integer units"
        )
        if expect is not None:
            diffs.append(_largest(one, expect))
            print(f"one-process SDNN: largest |one-process - expected| difference: {diffs[-1]} integer units")
    return 0 if max(diffs) == 0 else 1


class _Plan:
    """Which part of the file the emulator runs, and on what."""

    def __init__(self, first_layer: int, probe_block: int | None, what: str) -> None:
        self.first_layer, self.probe_block, self.what = first_layer, probe_block, what


def _emulator_plan(types: list[str], skip: int) -> _Plan:
    unmodelled = [i for i, t in enumerate(types) if t not in MODELLED]
    if not unmodelled:
        return _Plan(
            skip, None, "ran the whole network" if not skip else f"ran layers {skip}-{len(types) - 1}"
        )
    last = max(unmodelled)
    first = next((i for i in range(last + 1, len(types)) if types[i] == "dense"), None)
    if first is None:
        raise NetxError(f"the emulator models no layer after layer {last} ({types[last]})")
    # netx builds one block per layer from skip_layers on, except flatten and an Input without neuron.
    blocks = [i for i in range(skip, first) if types[i] not in ("flatten",)]
    kinds = ", ".join(sorted({types[i] for i in unmodelled}))
    what = (
        f"the file has {kinds} layers ({', '.join(map(str, unmodelled))}), which the emulator does not model; it "
        f"ran layers {first}-{len(types) - 1} on the messages Lava's layer {last} sent"
    )
    return _Plan(first, len(blocks) - 1, what)


def _emulator_input(plan: _Plan, data: np.ndarray, steps: int, lava) -> np.ndarray:
    """The (T, n_in) integers into the part of the network ``plan`` names: ``data``, or what Lava's probed
    layer sent."""
    if plan.probe_block is None:
        x = data.reshape(-1, data.shape[-1])  # inputs are flat here: the network has no convolutions
        return np.stack([x[:, t % x.shape[1]] for t in range(steps)])
    probe = lava.probe
    # netx flattens a block's (x, y, f) output for the next Dense with transpose([2, 1, 0]).flatten().
    return np.stack([np.asarray(probe[..., t]).T.reshape(-1) for t in range(steps)])


def _emulate(args: argparse.Namespace, plan: _Plan, x: np.ndarray, lava) -> np.ndarray:
    """The emulator's outputs (*out_shape, T) over the part of the network ``plan`` names, fed ``x``."""
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.network import load_network

    net = load_network(args.file, first_layer=plan.first_layer)
    out = Emulator(net, sigma_delta=args.sigma_delta, check_limits=False).run(x)  # (T, n_out)
    return out.T.reshape(lava.outputs.shape)


def _load(path: Path, what: str) -> np.ndarray:
    try:
        return np.load(path)
    except (OSError, ValueError) as exc:
        raise NetxError(f"{what} {path} is not a readable .npy array: {exc}") from exc


def _largest(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.abs(np.asarray(a, np.int64) - np.asarray(b, np.int64)).max())
