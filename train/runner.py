"""The training run: rsl-rl's ``OnPolicyRunner`` with checkpoints that describe themselves, a one-line log, and
nothing on disk but states of finished iterations, each written whole."""

from __future__ import annotations

import random
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from neuroflyer.compat import rsl_rl
from neuroflyer.compat.rsl_rl import IterationStats, ReportingRunner, checkpoint_bytes
from neuroflyer.folder_lock import check_free
from neuroflyer.models.actor import CheckpointError, describe_actor
from neuroflyer.models.threads import torch_threads
from neuroflyer.train import run_dir
from neuroflyer.train.checkpoint import check_resumable, read_training_checkpoint
from neuroflyer.train.config import TrainConfig
from neuroflyer.train.vec_env import AstrobeeVecEnv


class AstrobeeRunner(ReportingRunner):
    """Adds the ``neuroflyer`` block (architecture, config, command, curriculum) to every checkpoint and prints
    one line per iteration (rsl-rl's own 80-column block still goes to TensorBoard).

    Each finished iteration is serialised at once; every save writes those bytes, never the live networks,
    which an interrupt may catch halfway through the next PPO update.
    """

    def __init__(self, env: AstrobeeVecEnv, cfg: TrainConfig, log_dir: Path, command: str):
        super().__init__(env, cfg.to_rsl_rl(), log_dir=str(log_dir), device="cpu")
        self.run_cfg = cfg
        self.command = command
        self._t0 = time.time()
        self.finished: tuple[int, bytes] | None = None
        """The last finished iteration and its checkpoint, as it was when the iteration finished."""
        self.last_saved: tuple[int, Path] | None = None
        """The iteration and path of the last checkpoint written."""

    def block(self) -> dict:
        """The ``neuroflyer`` block, describing the policy as it is (not as it was meant to be)."""
        return {
            **describe_actor(self.alg.policy.actor),
            "config": self.run_cfg.to_dict(),
            "command": self.command,
            "iteration": self.current_learning_iteration,
            "curriculum": self.env.curriculum_state(),
        }

    def iteration_finished(self, stats: IterationStats) -> None:
        self.finished = (stats.iteration, checkpoint_bytes(self, {"neuroflyer": self.block()}))
        self._print(stats)

    def save(self, path: str, infos=None):
        """rsl-rl's periodic and final saves, which it makes only just after an iteration finished."""
        if self.finished is None:
            raise RuntimeError("rsl-rl asked to save before any iteration finished")
        self._write(Path(path))

    def save_finished(self) -> Path | None:
        """The last finished iteration's checkpoint (after an interrupt), unless it is on disk already."""
        if self.finished is None:
            return None
        iteration = self.finished[0]
        if self.last_saved is not None and self.last_saved[0] == iteration:
            return self.last_saved[1]
        path = run_dir.checkpoint_path(Path(self.log_dir), iteration)
        self._write(path)
        return path

    def _write(self, path: Path) -> None:
        iteration, data = self.finished
        if self.last_saved != (iteration, path):
            run_dir.atomic_write(path, data)
            self.last_saved = (iteration, path)

    def _print(self, stats: IterationStats) -> None:
        means = _episode_means(stats.step_logs)
        reward = statistics.mean(stats.episode_returns) if stats.episode_returns else float("nan")
        steps = self.num_steps_per_env * self.env.num_envs
        rate = steps / (stats.collection_time + stats.learn_time)
        print(
            f"it {stats.iteration:4d}/{stats.last_iteration}  reward {reward:7.3f}  "
            f"success {means.get('success', float('nan')):5.2f}  "
            f"pos {100 * means.get('final_position_m', float('nan')):6.2f} cm  "
            f"ang {means.get('final_orientation_deg', float('nan')):6.2f} deg  "
            f"difficulty {means.get('difficulty', 1.0):.1f}  "
            f"std {self.alg.policy.action_std.mean().item():.3f}  "
            f"{rate:7.0f} steps/s (collect {stats.collection_time:.2f} s, update {stats.learn_time:.2f} s)  "
            f"{(time.time() - self._t0) / 60:5.1f} min",
            flush=True,
        )


def _episode_means(step_logs: list[dict]) -> dict[str, float]:
    out = {}
    for key in ("final_position_m", "final_orientation_deg", "success"):
        values = [e[f"/episode/{key}"] for e in step_logs if f"/episode/{key}" in e]
        values = torch.cat(values) if values else torch.zeros(0)
        out[key] = values.mean().item() if len(values) else float("nan")
    if step_logs:
        out["difficulty"] = float(step_logs[-1]["/curriculum/difficulty"])
    return out


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002 - libraries that draw from numpy's global stream
    torch.manual_seed(seed)


def train(
    cfg: TrainConfig,
    out_dir: Path,
    resume: Path | None = None,
    command: str | None = None,
    allow_package_data: bool = False,
) -> Path:
    """Train, writing ``config.json``, TensorBoard logs and ``model_<it>.pt`` into ``out_dir``.

    Everything that can be checked (the config, the checkpoint resumed, the directory) is checked before any
    work starts; ``out_dir`` is locked for the run (a second run into it is refused). ``allow_package_data``
    lets it be in the package's data. Returns the path of the last checkpoint written. On an interrupt (Ctrl-C,
    or SIGTERM / SIGHUP through ``neuroflyer.signals``) it saves the last finished iteration, if not saved
    yet, and re-raises.
    """
    command = command or shlex.join(["neuroflyer", *sys.argv[1:]])
    check_free(out_dir, "run directory (--out)")
    cfg.validate()
    saved = read_training_checkpoint(resume) if resume is not None else None
    if saved is not None:
        check_resumable(cfg, saved.config)
    first = saved.first_iteration if saved else 0
    run_dir.check(out_dir, first, resuming=saved is not None, allow_package_data=allow_package_data)
    with torch_threads(cfg.torch_threads):
        seed_everything(cfg.seed)
        env = AstrobeeVecEnv(cfg.env, cfg.num_envs, seed=cfg.seed, curriculum=cfg.curriculum)
        runner = None
        try:
            runner = AstrobeeRunner(env, cfg, out_dir, command)
            if saved is not None:
                _resume(runner, env, saved)
            resumed = {"resumed_from": str(resume)} if resume is not None else {}
            # Locked before anything is written (nothing before this writes), checked again under the lock.
            with run_dir.lock(out_dir):
                run_dir.check(out_dir, first, saved is not None, allow_package_data)
                run_dir.write_config(out_dir, {"command": command, **resumed, **cfg.to_dict()})
                _learn(runner, cfg, fresh=saved is None)
        finally:
            env.close()
            if runner is not None and runner.writer is not None:
                runner.writer.close()
    return runner.last_saved[1]


def _learn(runner: AstrobeeRunner, cfg: TrainConfig, fresh: bool) -> None:
    try:
        runner.learn(cfg.iterations, init_at_random_ep_len=cfg.init_at_random_ep_len and fresh)
    except KeyboardInterrupt:
        path = runner.save_finished()
        said = f"saved {path}" if path else "no iteration had finished; nothing saved"
        print(f"interrupted: {said}", file=sys.stderr, flush=True)
        raise


def _resume(runner: AstrobeeRunner, env: AstrobeeVecEnv, saved) -> None:
    try:
        rsl_rl.resume(runner, saved.state)  # never rsl-rl's own load: it unpickles anything
    except Exception as exc:  # torch and rsl-rl raise KeyError, RuntimeError or ValueError for a bad state
        reason = (str(exc).strip().splitlines() or [repr(exc)])[0]
        raise CheckpointError(
            f"cannot resume from {saved.path}: its saved state does not load ({type(exc).__name__}: {reason})"
        ) from exc
    if saved.curriculum is not None:
        env.restore_curriculum(saved.curriculum)
