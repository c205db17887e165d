"""Training a Gymnasium task's ReLU actor with rsl-rl's PPO, and exporting it as a plain-tensor actor file.

The run is the Astrobee run's (``neuroflyer.train.runner``: checkpoints written whole from finished
iterations, the run directory checked and locked) over ``GymVecEnv``; at the end the actor, with rsl-rl's
observation normaliser folded into its first layer, is written to ``actor.pt`` (``neuroflyer.models.gym_actor``).
"""

from __future__ import annotations

import io
import shlex
import statistics
import sys
import time
from pathlib import Path

import torch

from neuroflyer.folder_lock import check_free
from neuroflyer.models.actor import describe_actor, fold_normalizer
from neuroflyer.models.gym_actor import make_mlp, save_gym_actor
from neuroflyer.models.threads import torch_threads
from neuroflyer.train import run_dir
from neuroflyer.train.gym_config import GymTrainConfig
from neuroflyer.train.gym_vec_env import GymVecEnv
from neuroflyer.train.runner import AstrobeeRunner, seed_everything

ACTOR_FILE = "actor.pt"
"""The exported actor's name in the run directory."""


class GymRunner(AstrobeeRunner):
    """The Astrobee runner's checkpoints, with a Gymnasium task's ``neuroflyer`` block and log line."""

    def block(self) -> dict:
        return {
            **describe_actor(self.alg.policy.actor),
            "env": self.run_cfg.env,
            "config": self.run_cfg.to_dict(),
            "command": self.command,
            "iteration": self.current_learning_iteration,
        }

    def _print(self, stats) -> None:
        ret = statistics.mean(stats.episode_returns) if stats.episode_returns else float("nan")
        steps = self.num_steps_per_env * self.env.num_envs
        rate = steps / (stats.collection_time + stats.learn_time)
        print(
            f"it {stats.iteration:4d}/{stats.last_iteration}  return {ret:9.2f}  "
            f"std {self.alg.policy.action_std.mean().item():.3f}  {rate:6.0f} steps/s  "
            f"{(time.time() - self._t0) / 60:5.1f} min",
            flush=True,
        )


NORMALIZER_EPS = 1e-2
"""rsl-rl's ``EmpiricalNormalization`` default: it divides by ``std + eps``."""


def actor_of_checkpoint(checkpoint: dict):
    """The actor of a ``train --env`` checkpoint (loaded with ``weights_only=True``), the normaliser folded in,
    and the actor file's ``neuroflyer`` block."""
    block = checkpoint["infos"]["neuroflyer"]
    state = {
        k[len("actor.") :]: v for k, v in checkpoint["model_state_dict"].items() if k.startswith("actor.")
    }
    actor = make_mlp(block["obs_dim"], block["hidden_dims"], block["action_dim"])
    actor.load_state_dict(state)
    norm = checkpoint.get("obs_norm_state_dict")
    if norm:
        fold_normalizer(actor, norm["_mean"].reshape(-1).clone(), norm["_std"].reshape(-1) + NORMALIZER_EPS)
    info = {k: block[k] for k in ("activation", "obs_dim", "hidden_dims", "action_dim", "env")}
    info.update(command=block["command"], seed=block["config"]["seed"], iteration=block["iteration"])
    return actor.eval(), info


def export_actor(checkpoint: str | Path, out: str | Path) -> Path:
    """Write the actor file of a ``train --env`` checkpoint (as the run does with its last one)."""
    actor, info = actor_of_checkpoint(torch.load(checkpoint, map_location="cpu", weights_only=True))
    save_gym_actor(actor, out, info)
    return Path(out)


def train_gym(
    cfg: GymTrainConfig, out_dir: Path, command: str | None = None, allow_package_data: bool = False
) -> Path:
    """Train, writing ``config.json``, TensorBoard logs, ``model_<it>.pt`` and ``actor.pt`` into ``out_dir``;
    returns the actor file's path. Everything is checked before any work starts; ``out_dir`` is locked. A
    directory in the package's data (``models/policies/``) needs ``allow_package_data``."""
    command = command or shlex.join(["neuroflyer", *sys.argv[1:]])
    check_free(out_dir, "run directory (--out)")
    cfg.validate()
    run_dir.check(out_dir, 0, resuming=False, allow_package_data=allow_package_data)
    with torch_threads(cfg.torch_threads):
        seed_everything(cfg.seed)
        env = GymVecEnv(cfg.env, cfg.num_envs, seed=cfg.seed)
        runner = None
        try:
            runner = GymRunner(env, cfg, out_dir, command)
            with run_dir.lock(out_dir):
                run_dir.check(out_dir, 0, resuming=False, allow_package_data=allow_package_data)
                run_dir.write_config(out_dir, {"command": command, **cfg.to_dict()})
                runner.learn(cfg.iterations)
                # The last finished iteration's checkpoint, read back as any checkpoint is (weights only).
                saved = torch.load(io.BytesIO(runner.finished[1]), map_location="cpu", weights_only=True)
                path = out_dir / ACTOR_FILE
                actor, info = actor_of_checkpoint(saved)
                save_gym_actor(actor, path, info)
        finally:
            env.close()
            if runner is not None and runner.writer is not None:
                runner.writer.close()
    return path
