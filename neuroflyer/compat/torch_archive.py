"""torch 2.3.1's zip checkpoint reader (``torch._C.PyTorchFileReader``), which has no public interface.

``torch.load`` reads a zip checkpoint through this reader, not Python's ``zipfile``; the two can disagree on
a crafted archive (duplicate names, data before the first entry). Listing the records and reading the
pickle through the same reader means what is checked is what ``torch.load`` would unpickle.
"""

from __future__ import annotations

from pathlib import Path

from neuroflyer.compat import require_version

WRITTEN_FOR = "2.3.1"

require_version("torch", WRITTEN_FOR, "neuroflyer's torch archive shim")

import torch  # noqa: E402 - only once the version is known to fit


def records(path: str | Path) -> list[str]:
    """The names of the records in the zip checkpoint ``path``, without the archive's folder prefix."""
    return list(torch._C.PyTorchFileReader(str(path)).get_all_records())


def record(path: str | Path, name: str) -> bytes:
    """The bytes of record ``name`` (as ``records`` lists it)."""
    return bytes(torch._C.PyTorchFileReader(str(path)).get_record(name))
