"""The one command line: ``neuroflyer <subcommand>``.

Each subcommand lives in its own module under ``neuroflyer.apps`` and exposes ``configure(parser)`` and
``run(args) -> int``. Modules are imported only when their subcommand runs, so ``neuroflyer --help`` stays
fast and does not pull in torch or Lava.
"""

from __future__ import annotations

import errno
import importlib
import signal
import sys
from typing import TYPE_CHECKING

from neuroflyer.signals import Terminated, interrupts_recorded, received, terminate_as_interrupt

if TYPE_CHECKING:
    import argparse

#: subcommand -> (module implementing it, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "fly": ("neuroflyer.apps.fly", "fly one episode with a backend and print its pose errors and timing"),
    "demo": ("neuroflyer.apps.demo", "fly the ANN and the SDNN in Lava on both tasks; print Tables I and II"),
    "eval": ("neuroflyer.apps.evaluate", "evaluate backends over seeded episodes and write the report"),
    "train": ("neuroflyer.apps.train", "train the PPO actor-critic with rsl-rl"),
    "export": ("neuroflyer.apps.export", "convert a trained actor into a netx SDNN file"),
    "verify": ("neuroflyer.apps.verify", "check the fast emulator against netx in Lava, bit for bit"),
    "finetune": (
        "neuroflyer.apps.finetune",
        "convert an actor and fine-tune the SDNN on the chip's arithmetic",
    ),
    "sweep": ("neuroflyer.apps.sweep", "the precision/operations frontier over hidden thresholds"),
    "study": (
        "neuroflyer.apps.study",
        "train, convert and evaluate over several training seeds; Table I and the stress table as mean ± SD",
    ),
    "bench": ("neuroflyer.apps.bench", "benchmarks: env, train, inference, lava"),
    "preflight": (
        "neuroflyer.apps.preflight",
        "first run on a new board: ground truth, open loop, closed loop, timing and power, in stages",
    ),
}


_DISK_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EIO)
"""Errors of a disk that refuses a write: one line and exit 2, like any error of the run's own outputs."""


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    import argparse  # here, not at the top: main installs its signal handlers before anything is imported

    class OneLineParser(argparse.ArgumentParser):
        """argparse's parser, whose refusal of an argument is one line (``--help`` still shows the usage)."""

        def error(self, message: str):
            self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")

    parser = OneLineParser(prog="neuroflyer", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    wanted = _requested_command(argv)
    for name, (module, help_text) in COMMANDS.items():
        cmd_parser = sub.add_parser(name, help=help_text, description=help_text)
        # Only the chosen subcommand's module is imported; the others just register their help line.
        if name == wanted:
            importlib.import_module(module).configure(cmd_parser)
    return parser


def _requested_command(argv: list[str] | None) -> str | None:
    args = sys.argv[1:] if argv is None else argv
    return next((a for a in args if not a.startswith("-")), None)


def main(argv: list[str] | None = None) -> int:
    # First, before any import that takes time: from here on Ctrl-C, SIGTERM and SIGHUP end the command with
    # one line and 130 or 128 + the signal's number, whatever it is doing (building its parser included).
    try:
        with terminate_as_interrupt(), interrupts_recorded():
            return _main(argv)
    except Terminated as exc:
        return _stopped(exc.signum)
    except KeyboardInterrupt:
        return _stopped(signal.SIGINT)
    except Exception:
        # A signal inside a C extension's import comes out as that library's ImportError (numpy's, torch's).
        if received() is not None:
            return _stopped(received())
        raise


def _stopped(signum: int) -> int:
    if signum == signal.SIGINT:
        print("neuroflyer: interrupted", file=sys.stderr)
    else:
        print(f"neuroflyer: stopped by {signal.Signals(signum).name}", file=sys.stderr)
    return 128 + signum


def _main(argv: list[str] | None) -> int:
    parser = build_parser(argv)
    if _requested_command(argv) in COMMANDS:  # the top-level help stays free of numpy
        from neuroflyer.apps.bounds import bound_plain_numbers

        bound_plain_numbers(parser)
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line as given, for records
    from neuroflyer.errors import NeuroflyerError
    from neuroflyer.folder_lock import release_all

    try:
        module = importlib.import_module(COMMANDS[args.command][0])
        return int(module.run(args) or 0)
    except NeuroflyerError as exc:
        print(f"neuroflyer {args.command}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno not in _DISK_ERRNOS:
            raise
        # A write outside the project's own writers (a library's log, say) that the disk refused.
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"neuroflyer {args.command}: cannot write {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    finally:
        release_all()  # the folders this command locked (neuroflyer.folder_lock)


if __name__ == "__main__":
    sys.exit(main())
