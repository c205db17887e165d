"""The one SigmaDelta choice: which fixed-point SigmaDelta arithmetic Lava and the emulator run.

- ``chip`` (the default): lava 0.10.0's stock SigmaDelta model (``PySigmaDeltaModelFixed``), which reproduces
  lava-dl's hardware-test ground truth. It sends ``delta >> state_exp`` and forgets the bits the shift cut.
  lava-dl's PilotNet ground truth (``output.npy``, which lava-dl's 2022 Loihi 2 hardware test asserts; the test
  is skipped without lava-loihi and no public log shows it passing) is reproduced exactly by this model and
  missed by the other. That evidence is 9 steps of a Conv-fed network: it does not cover Dense input from the
  host, 16-bit saturation of input messages, long runs or 24-bit wrap-around.
- ``corrected``: ``neuroflyer.netx.lava_models.PySigmaDeltaModelFixedCorrected`` (lava PR #875, merged after
  0.10.0): the cut bits stay in the residue and are sent later, so the reconstruction does not drift. A CPU
  model only; no chip is known to run it.

Every command that runs or converts an SDNN takes ``--sigma-delta`` (``add_argument``), records the choice as
``sigma_delta_model`` and passes the name on; nothing else decides it.
"""

from __future__ import annotations

import argparse

from neuroflyer.netx.errors import NetxError

CHIP = "chip"
CORRECTED = "corrected"
MODELS = (CHIP, CORRECTED)
"""The SigmaDelta models one can choose."""
DEFAULT_MODEL = CHIP
"""What every command runs unless told otherwise: the model that reproduces lava-dl's hardware-test ground truth."""


def check_model(name: str) -> str:
    """``name`` if it is one of ``MODELS``, else ``NetxError``."""
    if name not in MODELS:
        raise NetxError(f"unknown SigmaDelta model {name!r}; choose one of {', '.join(MODELS)}")
    return name


def is_corrected(name: str) -> bool:
    """Whether ``name`` selects the drift-corrected model (``NetxError`` for an unknown name)."""
    return check_model(name) == CORRECTED


def add_argument(parser: argparse.ArgumentParser) -> None:
    """``--sigma-delta {chip,corrected}``, default ``chip``, for any command that runs or converts an SDNN."""
    parser.add_argument(
        "--sigma-delta",
        choices=MODELS,
        default=DEFAULT_MODEL,
        help="SigmaDelta arithmetic: 'chip' (default) = lava 0.10.0's stock SigmaDelta model, which reproduces "
        "lava-dl's hardware-test ground truth (not covered: Dense input from the host, 16-bit saturation, long "
        "runs, 24-bit wrap); 'corrected' = the drift-corrected CPU model (lava PR #875)",
    )
