"""The training run: rsl-rl's ``OnPolicyRunner`` with checkpoints that describe themselves and a one-line log."""

from __future__ import annotations

import contextlib
import io
import json
import random
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from neuroflyer.envs import OBS_DIM
from neuroflyer.models.actor import ACTIVATION, HIDDEN_DIMS, CheckpointError
from neuroflyer.train.config import TrainConfig
from neuroflyer.train.vec_env import AstrobeeVecEnv


class AstrobeeRunner(OnPolicyRunner):
    """Adds the ``neuroflyer`` block (architecture, config, command) to every checkpoint and prints one line per
    iteration (rsl-rl's own 80-column block still goes to TensorBoard)."""

    def __init__(self, env: AstrobeeVecEnv, cfg: TrainConfig, log_dir: Path, command: str):
        super().__init__(env, cfg.to_rsl_rl(), log_dir=str(log_dir), device="cpu")
        self.run_cfg = cfg
        self.command = command
        self._t0 = time.time()
        self.last_saved_iteration: int | None = None

    def save(self, path: str, infos=None):
        block = {
            "activation": ACTIVATION,
            "obs_dim": OBS_DIM,
            "hidden_dims": list(HIDDEN_DIMS),
            "config": self.run_cfg.to_dict(),
            "command": self.command,
            "iteration": self.current_learning_iteration,
        }
        super().save(path, infos={**(infos or {}), "neuroflyer": block})
        self.last_saved_iteration = self.current_learning_iteration

    def log(self, locs: dict, width: int = 80, pad: int = 35):
        means = _episode_means(locs["ep_infos"])
        with contextlib.redirect_stdout(io.StringIO()):
            super().log(locs, width, pad)
        reward = statistics.mean(locs["rewbuffer"]) if locs["rewbuffer"] else float("nan")
        steps = self.num_steps_per_env * self.env.num_envs
        rate = steps / (locs["collection_time"] + locs["learn_time"])
        print(
            f"it {locs['it']:4d}/{locs['tot_iter'] - 1}  reward {reward:7.3f}  "
            f"success {means.get('success', float('nan')):5.2f}  "
            f"pos {100 * means.get('final_position_m', float('nan')):6.2f} cm  "
            f"ang {means.get('final_orientation_deg', float('nan')):6.2f} deg  "
            f"difficulty {means.get('difficulty', 1.0):.1f}  "
            f"std {self.alg.policy.action_std.mean().item():.3f}  "
            f"{rate:7.0f} steps/s (collect {locs['collection_time']:.2f} s, update {locs['learn_time']:.2f} s)  "
            f"{(time.time() - self._t0) / 60:5.1f} min",
            flush=True,
        )


def _episode_means(ep_infos: list[dict]) -> dict[str, float]:
    out = {}
    for key in ("final_position_m", "final_orientation_deg", "success"):
        values = [e[f"/episode/{key}"] for e in ep_infos if f"/episode/{key}" in e]
        values = torch.cat(values) if values else torch.zeros(0)
        out[key] = values.mean().item() if len(values) else float("nan")
    if ep_infos:
        out["difficulty"] = float(ep_infos[-1]["/curriculum/difficulty"])
    return out


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002 - libraries that draw from numpy's global stream
    torch.manual_seed(seed)


def read_checkpoint_config(path: Path) -> TrainConfig:
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        block = ckpt["infos"]["neuroflyer"]
    except Exception as exc:
        raise CheckpointError(f"{path} is not a neuroflyer training checkpoint ({exc})") from exc
    return TrainConfig.from_dict(block["config"])


def check_resumable(cfg: TrainConfig, saved: TrainConfig) -> None:
    """A resumed run must keep the networks and the environment it was trained with."""
    for section in ("policy", "env", "num_steps_per_env"):
        if getattr(cfg, section) != getattr(saved, section):
            raise CheckpointError(
                f"cannot resume: '{section}' differs from the checkpoint's "
                f"({getattr(saved, section)!r} in the checkpoint, {getattr(cfg, section)!r} requested)"
            )


def train(cfg: TrainConfig, out_dir: Path, resume: Path | None = None, command: str | None = None) -> Path:
    """Train, writing ``config.json``, TensorBoard logs and ``model_<it>.pt`` into ``out_dir``.

    Returns the path of the last checkpoint written (also on Ctrl-C, which saves before it re-raises).
    """
    command = command or shlex.join(["neuroflyer", *sys.argv[1:]])
    if resume is not None:
        check_resumable(cfg, read_checkpoint_config(resume))
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "config.json").write_text(json.dumps({"command": command, **cfg.to_dict()}, indent=2))
    torch.set_num_threads(cfg.torch_threads)
    seed_everything(cfg.seed)
    env = AstrobeeVecEnv(cfg.env, cfg.num_envs, seed=cfg.seed, curriculum=cfg.curriculum)
    runner = AstrobeeRunner(env, cfg, out_dir, command)
    if resume is not None:
        runner.load(str(resume))
        # rsl-rl stores the index of the last finished iteration; continue with the next one.
        runner.current_learning_iteration += 1
    start = runner.current_learning_iteration
    try:
        runner.learn(cfg.iterations, init_at_random_ep_len=cfg.init_at_random_ep_len and resume is None)
    except KeyboardInterrupt:
        path = out_dir / f"model_{runner.current_learning_iteration}.pt"
        runner.save(str(path))
        print(f"interrupted: saved {path}", file=sys.stderr)
        raise
    finally:
        env.close()
    last = max(runner.current_learning_iteration, start)
    return out_dir / f"model_{last}.pt"
