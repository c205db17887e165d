"""Reading a checkpoint file without running anything from it.

A torch checkpoint is a zip archive: ``data.pkl`` (a pickle) and the tensors' bytes in ``data/<i>``. A pickle
may call any importable function while it loads (``os.system``, say), so ``load_checkpoint_file(path)`` loads
only a checkpoint of plain data, in three steps, and raises ``CheckpointError`` (one line naming the file and
what it would need) at the first that fails:

1. the file is a zip archive holding only the records ``torch.save`` writes for plain data (``RECORDS``):
   torch's legacy formats, and a TorchScript archive (``constants.pkl``, ``code/``), which ``torch.load``
   hands to ``torch.jit.load`` whatever ``weights_only`` says, are refused;
2. every global the pickle names, read from its opcodes (nothing is executed), is one of ``ALLOWED_GLOBALS``
   (tensors rebuilt from storages, ``OrderedDict``), and no opcode names a class another way
   (``REFUSED_OPCODES``);
3. only then is it loaded, by ``torch.load(..., weights_only=True)`` (torch's own restricted unpickler).
"""

from __future__ import annotations

import pickletools
import re
from pathlib import Path

import torch

from neuroflyer.compat import torch_archive
from neuroflyer.models.checkpoint_state import CheckpointError

RECORDS = re.compile(r"data\.pkl|byteorder|version|\.data/version|\.data/serialization_id|data/\d+")
"""Record names (without the archive's folder) a plain-data ``torch.save`` writes."""

ALLOWED_GLOBALS = frozenset(
    {
        "collections OrderedDict",
        "torch._utils _rebuild_tensor_v2",
        "torch._utils _rebuild_parameter",
        *(
            f"torch {name}Storage"
            for name in (
                "Float",
                "Double",
                "Half",
                "BFloat16",
                "Long",
                "Int",
                "Short",
                "Char",
                "Byte",
                "Bool",
            )
        ),
    }
)
"""``module name`` pairs the pickle of a checkpoint may name."""

REFUSED_OPCODES = frozenset({"STACK_GLOBAL", "INST", "OBJ", "EXT1", "EXT2", "EXT4", "PERSID"})
"""Opcodes that name or build a class other than through a checked ``GLOBAL``, or a text persistent id
(torch writes ``BINPERSID``)."""

ZIP_MAGIC = b"PK\x03\x04"


def load_checkpoint_file(path: str | Path) -> object:
    """What ``path`` holds, loaded as the module docstring says; ``CheckpointError`` if it needs more."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise CheckpointError(f"{path} cannot be read ({exc.strerror or exc})") from exc
    if head != ZIP_MAGIC:
        raise CheckpointError(
            f"{path} is not a readable torch checkpoint (not torch's zip format; legacy formats are not read)"
        )
    try:
        names = torch_archive.records(path)
        pickle_bytes = torch_archive.record(path, "data.pkl") if "data.pkl" in names else None
    except Exception as exc:  # torch's reader raises RuntimeError for a damaged archive
        raise CheckpointError(f"{path} is not a readable torch checkpoint ({_first_line(exc)})") from exc
    odd = sorted(n for n in names if not RECORDS.fullmatch(n))
    if odd:
        raise CheckpointError(
            f"{path} holds {odd[0]!r}, which a checkpoint of plain data does not (a TorchScript archive or "
            "other code); refused: loading it could run code from the file"
        )
    if pickle_bytes is None:
        raise CheckpointError(f"{path} is not a torch checkpoint (no data.pkl)")
    check_pickle(pickle_bytes, path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several unrelated types for corrupt files
        raise CheckpointError(f"{path} is not a readable torch checkpoint ({_first_line(exc)})") from exc


def check_pickle(data: bytes, path: str | Path) -> None:
    """Raise ``CheckpointError`` unless the pickle ``data`` names only ``ALLOWED_GLOBALS`` (opcodes read, none
    executed)."""
    try:
        for op, arg, _ in pickletools.genops(data):
            if op.name in REFUSED_OPCODES:
                raise CheckpointError(
                    f"{path}: its pickle uses {op.name}, which a checkpoint of plain data does not; refused: "
                    "loading it could run code from the file"
                )
            if op.name == "GLOBAL" and arg not in ALLOWED_GLOBALS:
                raise CheckpointError(
                    f"{path}: its pickle calls {str(arg).replace(' ', '.')}, which is not a tensor or plain data; "
                    "refused: loading it would run code from the file"
                )
    except CheckpointError:
        raise
    except Exception as exc:  # a truncated or garbled pickle
        raise CheckpointError(f"{path} is not a readable torch checkpoint ({_first_line(exc)})") from exc


def _first_line(exc: BaseException) -> str:
    text = (str(exc).strip().splitlines() or [""])[0][:200]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
