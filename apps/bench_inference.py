"""``neuroflyer bench inference``: time one inference of the SDNN in Lava, in the emulator and as a torch ANN,
and one action of ``SdnnPolicy.act`` beside the torch actor's.

An inference is one Lava time step of the whole network for one robot; an action is one control step of
``act`` (encode, K Lava steps, decode) for one robot. The SDNN's calls are fed an observation walk, cycled there
and back (``there_and_back``), each robot at its own point of it. All timings run in this process, on one thread each
(torch's and numpy's BLAS), in interleaved rounds whose best counts (``_best_rates``), so their ratios are
comparable on a shared machine. Printed ratios: ``act`` at batch 1 against K network steps
of the emulator at batch 1, and ``act``'s actions per second at the large batch against torch's.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

import numpy as np

from neuroflyer.apps import bounds
from neuroflyer.netx.sigma_delta import add_argument as add_sigma_delta_argument


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--net", type=Path, default=None, help="netx file (default: a synthetic actor, converted)"
    )
    parser.add_argument(
        "--lava-steps", type=bounds.LAVA_STEPS, default=300, help="timed Lava steps (batch 1)"
    )
    parser.add_argument(
        "--batch", type=bounds.BATCH, default=1024, help="large batch for the emulator and torch"
    )
    parser.add_argument(
        "--seconds", type=bounds.SECONDS, default=1.0, help="time spent per emulator/torch measurement"
    )
    add_sigma_delta_argument(parser)


ROUNDS = 3
"""Rounds of every timing (``_best_rates``)."""


def _rate(fn, seconds: float, chunk: int = 64) -> float:
    """Calls of ``fn`` per second over about ``seconds``, after a warm-up; the clock is read every ``chunk``
    calls so its own cost stays out of sub-10-microsecond timings."""
    for _ in range(chunk):
        fn()
    n, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds or n < 3 * chunk:
        for _ in range(chunk):
            fn()
        n += chunk
    return n / elapsed


def _best_rates(calls: dict, seconds: float, rounds: int = ROUNDS) -> dict[str, float]:
    """Robots per second of each call, the best of ``rounds`` rounds that take the calls in turn, each for
    ``seconds / rounds``: a burst of load on the shared machine then falls on one round of each call rather
    than on one whole measurement, and the printed ratios compare rates taken side by side."""
    best = dict.fromkeys(calls, 0.0)
    for _ in range(rounds):
        for name, (fn, robots, chunk) in calls.items():
            best[name] = max(best[name], _rate(fn, seconds / rounds, chunk) * robots)
    return best


def run(args: argparse.Namespace) -> int:
    from threadpoolctl import threadpool_limits

    from neuroflyer.models.threads import torch_threads

    # A robot's controller gets one core: torch's threads and numpy's BLAS (the emulator's matmuls) alike,
    # which also keeps either from fighting the machine's other jobs.
    with torch_threads(1), threadpool_limits(1, user_api="blas"):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    import torch

    from neuroflyer.netx.convert import convert_actor
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.errors import NetxError
    from neuroflyer.netx.lava_run import run_in_lava
    from neuroflyer.netx.recipe import PLAIN
    from neuroflyer.netx.synthetic import episode_observations, scaled_random_actor
    from neuroflyer.netx.validate import load_astrobee_sdnn

    actor = scaled_random_actor(0)
    with tempfile.TemporaryDirectory() as tmp:
        path = args.net
        if path is None:
            path = Path(tmp) / "bench.net"
            convert_actor(
                actor,
                episode_observations(4, 500, seed=1),
                path,
                PLAIN.replace(sigma_delta=args.sigma_delta),
            )
        try:
            _, meta = load_astrobee_sdnn(path)  # a converted actor, 12 -> 6, with metadata
        except NetxError as exc:
            print(f"neuroflyer bench inference: {exc}")
            return 2
        emu1 = Emulator.from_file(path, batch=1, sigma_delta=args.sigma_delta)
        # Both backends see the same traffic as in flight: an observation walk, each held steps_per_control
        # steps (a constant input would leave the SDNN silent and flatter the event-driven emulator).
        k = meta.codec.steps_per_control
        obs = episode_observations(1, -(-(args.lava_steps + 20) // k), seed=2)
        x_seq, _ = meta.codec.quantize(np.repeat(obs, k, axis=0))
        lava = run_in_lava(path, x_seq, sigma_delta=args.sigma_delta)
        lava_rate = 1.0 / lava.seconds_per_step

        # The timed calls cycle through the walk there and back: a cycle that jumped from its end to its start
        # would teleport every robot once a lap, a change no flight makes (it overflows the hidden layers'
        # 16-bit messages), and the event-driven emulator would be timed on that.
        walk = obs[there_and_back(len(obs))]
        x_walk, _ = meta.codec.quantize(np.repeat(walk, k, axis=0))
        rows = itertools.cycle([x_walk[i : i + 1] for i in range(len(x_walk))])
        emu_b = Emulator.from_file(path, batch=args.batch, sigma_delta=args.sigma_delta)
        # Robots at different points of the walk, so their messages differ.
        offsets = np.arange(args.batch) * 7 % len(x_walk)
        batches = itertools.cycle([x_walk[(offsets + t) % len(x_walk)] for t in range(len(x_walk))])
        act1, act_b = _act_calls(path, walk, np.arange(args.batch) * 7 % len(walk), args)
        o1 = torch.as_tensor(obs[:1], dtype=torch.float32)
        ob = torch.as_tensor(np.repeat(obs[:1], args.batch, axis=0), dtype=torch.float32)
        calls = {  # (call, robots per call, calls between clock reads)
            "emu1": (lambda: emu1.step(next(rows)), 1, 64),
            "emu_b": (lambda: emu_b.step(next(batches)), args.batch, 64),
            "act1": (act1, 1, 8),
            "act_b": (act_b, args.batch, 8),
            "torch1": (lambda: actor(o1), 1, 64),
            "torch_b": (lambda: actor(ob), args.batch, 64),
        }
        with torch.no_grad():
            rates = _best_rates(calls, args.seconds)
        emu_rate1, emu_rate_b, act_rate1, act_rate_b, torch_rate1, torch_rate_b = rates.values()

    print("inference = one Lava time step of the whole network for one robot (torch: one forward pass)")
    print("one thread each: torch's intra-op threads and numpy's BLAS")
    print(f"SigmaDelta model: {args.sigma_delta}")
    print(f"{'backend':34s} {'inferences/s':>14s} {'us/inference':>13s} {'vs Lava':>9s}")
    rows = [
        ("Lava CPU fixed_pt, batch 1", lava_rate),
        ("emulator, batch 1", emu_rate1),
        (f"emulator, batch {args.batch}", emu_rate_b),
        ("torch float actor, batch 1", torch_rate1),
        (f"torch float actor, batch {args.batch}", torch_rate_b),
    ]
    for name, rate in rows:
        print(f"{name:34s} {rate:14,.0f} {1e6 / rate:13.2f} {rate / lava_rate:8.0f}x")
    print(f"Lava: {lava.seconds_per_step * 1e3:.2f} ms/step over {args.lava_steps} timed steps")
    print()
    print(f"action = one control step of SdnnPolicy.act (K = {k} Lava steps), host input path")
    print(f"{'controller':34s} {'actions/s':>14s} {'us/action':>13s}")
    for name, rate in [
        ("SdnnPolicy.act, batch 1", act_rate1),
        (f"SdnnPolicy.act, batch {args.batch}", act_rate_b),
        ("torch float actor, batch 1", torch_rate1),
        (f"torch float actor, batch {args.batch}", torch_rate_b),
    ]:
        print(f"{name:34s} {rate:14,.0f} {1e6 / rate:13.2f}")
    print(
        f"act at batch 1 / (K x emulator network step at batch 1): {emu_rate1 / (k * act_rate1):.2f}; "
        f"act's actions/s at batch {args.batch} / torch's: {act_rate_b / torch_rate_b:.3f}"
    )
    return 0


def there_and_back(n: int) -> np.ndarray:
    """Indices 0, 1, ..., n - 1, n - 2, ..., 1: a walk of n points that, cycled, never jumps."""
    return np.r_[0:n, n - 2 : 0 : -1]


def _act_calls(path: Path, obs: np.ndarray, offsets: np.ndarray, args):
    """One ``SdnnPolicy.act`` call at batch 1 and one at ``args.batch`` each, on the observation walk (each
    robot at its own point of it), as one long episode per batch."""
    from neuroflyer.processes.policy import SdnnPolicy

    calls = []
    for batch in (1, args.batch):
        policy = SdnnPolicy.load(path, sigma_delta=args.sigma_delta)
        walk = [obs[(offsets[:batch] + t) % len(obs)] for t in range(len(obs))]
        feed = itertools.cycle([w[0] for w in walk] if batch == 1 else walk)
        calls.append(lambda p=policy, f=feed: p.act(next(f)))
    return calls[0], calls[1]
