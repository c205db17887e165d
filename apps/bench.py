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
    # As in the top-level CLI, only the chosen benchmark's module is imported.
    from neuroflyer.cli import current_argv

    argv = current_argv()
    args = argv[argv.index("bench") + 1 :] if "bench" in argv else []
    wanted = next((a for a in args if not a.startswith("-")), None)
    for name, help_text in BENCHES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == wanted:
            importlib.import_module(f"neuroflyer.apps.bench_{name}").configure(p)


def run(args: argparse.Namespace) -> int:
    return importlib.import_module(f"neuroflyer.apps.bench_{args.bench}").run(args)
