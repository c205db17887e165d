"""The options every command that runs a Lava backend shares: the board of the ``loihi2`` backend
(``--loihi-gen``, ``--partition``, ``--board``, ``--loihi-host``), the input path and the watchdog's bound,
and the SDNN process's model (``--sdnn-model``, ``add_sdnn_model_arg``).

``fly``, ``eval``, ``verify``, ``bench lava``, ``demo`` and ``preflight`` add them with ``add_board_args`` (and
``add_run_args``) and read them back with ``lava_options`` (one ``netx.run_config.LavaOptions``) and
``board_from_args``, which refuses a ``loihi2`` run in one line when
lava-loihi is missing (``netx.run_config.LOIHI_MISSING``) or no board is named, by option or by the variables
lava-loihi itself reads (``PARTITION``, ``BOARD``, ``NXSDKHOST``, ``LOIHI_GEN``).
"""

from __future__ import annotations

import argparse
import os

from neuroflyer.apps import bounds
from neuroflyer.errors import NeuroflyerError

BOARD_VARIABLES = {"partition": "PARTITION", "board": "BOARD", "host": "NXSDKHOST"}
"""Where lava-loihi looks for the board when no option names one (``lava.utils.loihi``, ``lava.utils.slurm``)."""
GEN_VARIABLE = "LOIHI_GEN"
NO_BOARD = (
    "the loihi2 backend needs a board: give --partition (SLURM partition, e.g. kp or oheogulch), --board "
    "(SLURM node) or --loihi-host (Ethernet host), or set PARTITION, BOARD or NXSDKHOST"
)


class BoardNotSelected(NeuroflyerError, ValueError):
    """A loihi2 run without a board; the message names the options and variables that select one."""


def add_backend_arg(parser: argparse.ArgumentParser, help_text: str, default: str = "lava-cpu") -> None:
    """``--backend``, one of the Lava backends (``netx.run_config.LAVA_BACKENDS``)."""
    from neuroflyer.netx.run_config import LAVA_BACKENDS

    parser.add_argument("--backend", choices=LAVA_BACKENDS, default=default, help=help_text)


def add_board_args(parser: argparse.ArgumentParser, power: bool = False) -> None:
    """``--loihi-gen``, ``--partition``, ``--board``, ``--loihi-host`` and ``--loihi-chips`` (and, with ``power``,
    ``--loihi-power-steps``) in one group."""
    from neuroflyer.netx.loihi2 import CHIP_GENERATIONS, Loihi2Options

    g = parser.add_argument_group("loihi2 backend (needs lava-loihi; see docs/loihi2_first_run.md)")
    g.add_argument(
        "--loihi-gen",
        choices=CHIP_GENERATIONS,
        default=None,
        help=f"chip generation (default ${GEN_VARIABLE}, else {Loihi2Options().loihi_gen}; N3C1: Kapoho Point)",
    )
    g.add_argument(
        "--partition", default=None, help="SLURM partition (e.g. kp, oheogulch; default $PARTITION)"
    )
    g.add_argument("--board", default=None, help="SLURM board (node) instead of a partition (default $BOARD)")
    g.add_argument(
        "--loihi-host", default=None, help="board host over Ethernet, no SLURM (default $NXSDKHOST)"
    )
    g.add_argument(
        "--loihi-chips", type=bounds.CHIPS, default=None, help="chips on the board (default: 8 on kp)"
    )
    if power:
        g.add_argument(
            "--loihi-power-steps",
            type=bounds.number(int, 0, bounds.LAVA_STEPS_MAX, "hours of power measurement"),
            default=Loihi2Options().power_steps,
            help="Lava steps of each power pass (default 10000; 0: none)",
        )


def add_run_args(parser: argparse.ArgumentParser) -> None:
    """``--input-path`` and ``--stall-timeout``."""
    from neuroflyer.lava_runtime import STALL_TIMEOUT_S
    from neuroflyer.netx.run_config import HOST_INPUT, INPUT_PATHS

    g = parser.add_argument_group("Lava backends")
    g.add_argument(
        "--input-path",
        choices=INPUT_PATHS,
        default=HOST_INPUT,
        help="where the observation is Delta-encoded: host (default, the chip's graph: 16-bit messages, remainder "
        "carried) or netx (CPU only: netx's Input block, unbounded int32 messages)",
    )
    g.add_argument(
        "--stall-timeout",
        type=bounds.STALL_SECONDS,
        default=STALL_TIMEOUT_S,
        metavar="S",
        help=f"end a Lava run when no step completes for S seconds (default {STALL_TIMEOUT_S:g}; 0: never)",
    )


def add_sdnn_model_arg(parser: argparse.ArgumentParser) -> None:
    """``--sdnn-model {one-process,netx}`` (``netx.run_config.SDNN_MODELS``); default: the backend's own."""
    from neuroflyer.netx.run_config import DEFAULT_SDNN_MODEL, NETX_MODELS, SDNN_MODELS

    parser.add_argument(
        "--sdnn-model",
        choices=SDNN_MODELS,
        default=None,
        help=f"the SDNN process's model on lava-cpu: {DEFAULT_SDNN_MODEL} (default: the whole network in one "
        f"process, the bit-exact emulator) or {NETX_MODELS} (netx's blocks on lava's CPU models, one process per "
        f"layer: the reference); loihi2 always runs netx's blocks",
    )


def lava_options(args: argparse.Namespace, backends=("lava-cpu",)):
    """The Lava run options of the command line, one ``netx.run_config.LavaOptions``: ``--input-path``,
    ``--sdnn-model``, ``--stall-timeout`` and ``--sigma-delta`` where the command has them (else the defaults),
    checked for every Lava backend among ``backends`` (``NetxError`` in one line); those of the first of them
    (``lava-cpu`` where none is). Every command that flies Lava (``fly``, ``eval`` and ``--stress``, ``demo``,
    ``preflight``, ``bench lava``, the study's commands) reads them here, and ``LavaOptions.on`` moves them to
    another backend."""
    from neuroflyer.lava_runtime import STALL_TIMEOUT_S
    from neuroflyer.netx.run_config import HOST_INPUT, LAVA_BACKENDS, LavaOptions
    from neuroflyer.netx.sigma_delta import DEFAULT_MODEL

    given = {
        "sigma_delta": getattr(args, "sigma_delta", None) or DEFAULT_MODEL,
        "input_path": getattr(args, "input_path", None) or HOST_INPUT,
        "sdnn_model": getattr(args, "sdnn_model", None),
        "stall_s": stall_s(args) if hasattr(args, "stall_timeout") else STALL_TIMEOUT_S,
    }
    checked = [LavaOptions(backend=b, **given) for b in backends if b in LAVA_BACKENDS]
    return checked[0] if checked else LavaOptions(**given)


def stall_s(args: argparse.Namespace) -> float | None:
    """The watchdog's bound from ``--stall-timeout`` (None: off)."""
    value = float(args.stall_timeout)
    if value < 0 or value != value:
        raise BoardNotSelected(f"--stall-timeout must be 0 (off) or more seconds, not {args.stall_timeout}")
    return value or None


def board_from_args(args: argparse.Namespace, backends, power_steps: int | None = None):
    """The ``Loihi2Options`` of the command line; for a run that flies ``loihi2``, checked first.

    Raises:
        BackendUnavailable: ``loihi2`` is among ``backends`` and lava-loihi is not installed.
        BoardNotSelected: ``loihi2`` is among ``backends`` and neither an option nor a variable names a board.
    """
    from neuroflyer.netx.loihi2 import CHIP_GENERATIONS, Loihi2Options
    from neuroflyer.netx.run_config import require_backend

    chips = getattr(args, "loihi_chips", None)
    if chips is not None and chips < 1:
        raise BoardNotSelected(f"--loihi-chips must be at least 1, not {chips}")
    given = {"partition": args.partition, "board": args.board, "host": args.loihi_host}
    where = {k: v or os.environ.get(BOARD_VARIABLES[k]) or None for k, v in given.items()}
    gen = args.loihi_gen or os.environ.get(GEN_VARIABLE) or Loihi2Options().loihi_gen
    if gen not in CHIP_GENERATIONS:
        raise BoardNotSelected(
            f"${GEN_VARIABLE}={gen} is no Loihi 2 generation; use one of {', '.join(CHIP_GENERATIONS)}"
        )
    steps = power_steps if power_steps is not None else getattr(args, "loihi_power_steps", None)
    options = Loihi2Options(
        loihi_gen=gen,
        num_chips=chips,
        **({"power_steps": steps} if steps is not None else {}),
        **where,
    )
    if "loihi2" in backends:
        require_backend("loihi2")
        if not any(where.values()):
            raise BoardNotSelected(NO_BOARD)
    return options
