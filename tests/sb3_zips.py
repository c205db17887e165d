"""Real stable-baselines3 zips for the tests, made by SB3 itself (tiny networks, a few hundred steps), and a
way to rewrite one entry by entry into a hostile file."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import pytest
import torch

HIDDEN = [16, 16]
STEPS = 300
LEARNING_STARTS = 100


def train_zip(algo: str, env_id: str, out: Path, **policy_kwargs) -> Path:
    """SB3's ``model.save`` of a ``algo`` ("TD3" or "SAC") trained ``STEPS`` steps on ``env_id``."""
    sb3 = pytest.importorskip("stable_baselines3", reason="stable-baselines3 is in the dev group")
    import gymnasium

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cls = getattr(sb3, algo)
        kwargs = {"net_arch": list(HIDDEN), **policy_kwargs}
        env = gymnasium.make(env_id)
        model = cls(
            "MlpPolicy", env, policy_kwargs=kwargs, learning_starts=LEARNING_STARTS, seed=0, device="cpu"
        )
        model.learn(STEPS)
        model.save(out)
        env.close()
    finally:
        torch.set_num_threads(threads)
    return out


def rewrite(src: Path, out: Path, replace: dict | None = None, add: list | None = None) -> Path:
    """A copy of the zip ``src`` with entries' bytes replaced (``name -> bytes``) and ``(ZipInfo or name,
    bytes)`` entries added."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, replace.get(info.filename, zin.read(info)))
        for info, blob in add or []:
            zout.writestr(info, blob)
    return out


def saved(obj) -> bytes:
    """``torch.save``'s bytes of ``obj`` (what SB3 writes into ``policy.pth``)."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def policy_state(path: Path) -> dict:
    """The ``policy.pth`` state dict of an SB3 zip of the tests' own making (trusted: made in the test)."""
    with zipfile.ZipFile(path) as zf:
        return torch.load(io.BytesIO(zf.read("policy.pth")), weights_only=True)
