"""``neuroflyer bench <what>``: throughput benchmarks, each reported against a baseline run in the same process."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import os
import platform
import sys
import time
from pathlib import Path

BENCHES = {
    "env": "vectorised environment vs raw mujoco.rollout",
    "train": "PPO collection and update throughput",
    "inference": "emulator vs Lava vs torch per inference",
    "lava": "wall time per Lava step of the closed-loop graph, one-process SDNN vs netx blocks vs Lava floor",
}


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="WHAT", required=True)
    # The benchmark modules import only argparse and numpy at the top, so registering them all stays cheap.
    for name, help_text in BENCHES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        importlib.import_module(f"neuroflyer.apps.bench_{name}").configure(p)
        p.add_argument(
            "--publish",
            type=Path,
            default=None,
            metavar="FILE.md",
            help="also write what the benchmark prints as its section of FILE.md (e.g. docs/benchmarks.md)",
        )


def run(args: argparse.Namespace) -> int:
    bench = importlib.import_module(f"neuroflyer.apps.bench_{args.bench}")
    if args.publish is None:
        return bench.run(args)
    from neuroflyer.paths import TEXT, check_output

    check_output(args.publish, "--publish", TEXT)
    printed = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, printed)):
        status = bench.run(args)
    if status == 0:
        publish_section(args.publish, args.bench, " ".join(args.argv), printed.getvalue())
    return status


def publish_section(path: Path, name: str, command: str, text: str) -> None:
    """Replace (or add) benchmark ``name``'s section of the Markdown page ``path``, sections in ``BENCHES`` order.

    A section is its heading, the command that printed it, the machine, and the printed text verbatim.
    """
    from neuroflyer.atomic import write_text

    sections = _sections(path.read_text()) if path.is_file() else {}
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.system()}"
    sections[name] = (
        f"## bench {name}: {BENCHES[name]}\n\n`neuroflyer {command}` on {machine}, {time.strftime('%Y-%m-%d')}:"
        f"\n\n```\n{text.rstrip()}\n```\n"
    )
    head = (
        "# Benchmarks\n\nEach section is what `neuroflyer bench NAME --publish docs/benchmarks.md` printed; speed "
        "targets are ratios against a baseline run in the same process, since these machines are shared.\n"
    )
    body = "\n".join(sections[n] for n in BENCHES if n in sections)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, head + "\n" + body)


def _sections(text: str) -> dict[str, str]:
    found = {}
    for chunk in text.split("\n## bench ")[1:]:
        name = chunk.split(":", 1)[0].strip()
        if name in BENCHES:
            found[name] = "## bench " + chunk.rstrip() + "\n"
    return found


class _Tee(io.TextIOBase):
    """Writes to the terminal and to a buffer at once."""

    def __init__(self, *streams):
        self.streams = streams

    def write(self, text: str) -> int:
        for stream in self.streams:
            stream.write(text)
        return len(text)

    def flush(self) -> None:
        for stream in self.streams:
            stream.flush()
