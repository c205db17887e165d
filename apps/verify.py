"""``neuroflyer verify``: one input sequence through the emulator and through netx in Lava; they must agree to
the last integer.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from neuroflyer.netx.errors import NetxError

RANDOM_INPUT_LIMIT = 256
"""Random inputs of files without metadata stay in slayer's 8-bit input range [-256, 254] (x * 64)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="netx SDNN file (.net)")
    parser.add_argument("--steps", type=int, default=500, help="Lava time steps (default 500)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the input sequence")
    parser.add_argument("--stock-sigma-delta", action="store_true", help="use lava 0.10.0's SigmaDelta model")


def input_sequence(path: Path, steps: int, seed: int) -> tuple[np.ndarray, str]:
    """The integer inputs (steps, n_in) for ``path``, and a line saying what they are."""
    from neuroflyer.netx import fixed_point as fp
    from neuroflyer.netx.synthetic import episode_observations
    from neuroflyer.netx.validate import load_any

    net, meta = load_any(path)  # the check every backend makes
    rng = np.random.default_rng(seed)
    if meta is not None:
        k = meta.steps_per_control
        n_ctrl = -(-steps // k)
        length = max(n_ctrl // 2, 1)
        obs = episode_observations(-(-n_ctrl // length), length, seed=seed, limit=min(4.0, meta.obs_limit))
        x, _ = fp.quantize_observation(np.repeat(obs[:n_ctrl], k, axis=0)[:steps], meta)
        return x, f"synthetic observations held {k} steps each, quantized with the file's metadata"
    if net.input_is_delta:
        walk = np.cumsum(rng.integers(-24, 25, size=(steps, net.n_in)), axis=0)
        x = np.clip(walk, -RANDOM_INPUT_LIMIT, RANDOM_INPUT_LIMIT - 2)
        return x, f"seeded random walk of input ints within [-{RANDOM_INPUT_LIMIT}, {RANDOM_INPUT_LIMIT - 2}]"
    spikes = rng.integers(-(1 << 14), 1 << 14, size=(steps, net.n_in)) * (rng.random((steps, net.n_in)) < 0.3)
    return spikes, "seeded sparse random graded spikes within 16 bits into the first Dense"


def run(args: argparse.Namespace) -> int:
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.lava_run import run_in_lava

    sigma_delta = "chip" if args.stock_sigma_delta else "corrected"
    # A NetxError here, before Lava starts, is printed by the CLI as one line with exit status 2.
    if args.steps < 1:
        raise NetxError(f"--steps must be >= 1, got {args.steps}")
    x, what = input_sequence(args.file, args.steps, args.seed)
    emulated = Emulator.from_file(args.file, sigma_delta=sigma_delta).run(x)
    lava = run_in_lava(args.file, x, sigma_delta=sigma_delta)
    diff = int(np.abs(emulated.astype(np.int64) - lava.outputs.astype(np.int64)).max())
    model = f"SigmaDelta model {sigma_delta}"
    print(f"{args.file}: {args.steps} steps, {what}; {model}")
    print(f"output range [{lava.outputs.min()}, {lava.outputs.max()}] (integer units)")
    print(f"largest |emulator - Lava| difference: {diff} integer units")
    return 0 if diff == 0 else 1
