"""One shim per library whose private parts the project relies on; each checks the version it was written for.

Nothing outside these modules touches a private attribute of lava-nc, lava-dl, rsl-rl-lib or torch.
"""

from __future__ import annotations

import importlib.metadata

from neuroflyer.errors import NeuroflyerError


class UnsupportedVersion(NeuroflyerError, RuntimeError):
    """An installed library has another version than the one a shim was written against."""


def require_version(distribution: str, written_for: str, what: str) -> None:
    """Raise ``UnsupportedVersion`` unless ``distribution`` is installed at exactly ``written_for``."""
    try:
        found = importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        found = "not installed"
    if found != written_for:
        raise UnsupportedVersion(
            f"{what} is written for {distribution} {written_for}, found {found}; install the locked "
            f"environment (./nf syncs it from uv.lock)"
        )
