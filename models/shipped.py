"""Where the shipped artefacts live (``models/policies/``; its README gives the command and seed of each)."""

from pathlib import Path

POLICIES = Path(__file__).resolve().parent / "policies"
DEFAULT_POLICY = POLICIES / "astrobee_ppo.pt"
"""The shipped PPO policy (rsl-rl checkpoint)."""
DEFAULT_NET = POLICIES / "astrobee_sdnn.net"
"""The shipped SDNN, exported from the shipped policy."""


def display_path(path: str | Path) -> str:
    """``path`` as a report records it: ``models/policies/NAME`` for a shipped file (the same on every machine),
    else as given."""
    path = Path(path)
    if path.resolve().parent == POLICIES:
        return f"models/policies/{path.name}"
    return str(path)
