"""``neuroflyer bench <what>``: throughput benchmarks, each reported against a baseline run in the same process."""

from __future__ import annotations

import argparse
import importlib

BENCHES = {
    "env": "vectorised environment vs raw mujoco.rollout",
    "train": "PPO collection and update throughput",
    "inference": "emulator vs Lava vs torch per inference",
    "lava": "wall time per Lava step of the closed-loop graph",
}


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="WHAT", required=True)
    # The benchmark modules import only argparse and numpy at the top, so registering them all stays cheap.
    for name, help_text in BENCHES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        importlib.import_module(f"neuroflyer.apps.bench_{name}").configure(p)


def run(args: argparse.Namespace) -> int:
    return importlib.import_module(f"neuroflyer.apps.bench_{args.bench}").run(args)
