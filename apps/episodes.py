"""Flying seeded episodes and measuring them: the one evaluation path every backend goes through."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from neuroflyer.envs import AstrobeeEnv, EnvConfig
from neuroflyer.envs.astrobee_env import SUCCESS_ORIENTATION_DEG, SUCCESS_POSITION_M


@dataclass
class Episode:
    """One flown episode, errors measured after every control step."""

    task: str
    """``undock`` or ``random``."""
    seed: int
    """Episode seed (fixes the goal and any randomised dynamics)."""
    position_error_m: np.ndarray
    """(T,) distance to the goal after each control step."""
    orientation_error_deg: np.ndarray
    """(T,) angle to the goal attitude after each control step."""
    observations: np.ndarray
    """(T, 12) the observation each action was computed from."""
    actions: np.ndarray
    """(T, 6) the applied actions."""
    failed: bool = False
    """The episode terminated early (left the workspace or the simulation blew up)."""
    timing: dict = field(default_factory=dict)
    """Wall-clock figures of the run that flew it (Lava backends: compile, start-up, ms per Lava step)."""
    counts: dict = field(default_factory=dict)
    """Activity of the network that flew it (SDNN backends: messages, synaptic operations, saturation)."""

    @property
    def final_position_m(self) -> float:
        return float(self.position_error_m[-1])

    @property
    def final_orientation_deg(self) -> float:
        return float(self.orientation_error_deg[-1])

    @property
    def rmse_position_m(self) -> float:
        return float(np.sqrt(np.mean(self.position_error_m**2)))

    @property
    def rmse_orientation_deg(self) -> float:
        return float(np.sqrt(np.mean(self.orientation_error_deg**2)))

    @property
    def success(self) -> bool:
        ok = (
            self.final_position_m < SUCCESS_POSITION_M
            and self.final_orientation_deg < SUCCESS_ORIENTATION_DEG
        )
        return ok and not self.failed

    def summary(self) -> dict:
        return {
            "task": self.task,
            "seed": self.seed,
            "final_position_m": self.final_position_m,
            "final_orientation_deg": self.final_orientation_deg,
            "rmse_position_m": self.rmse_position_m,
            "rmse_orientation_deg": self.rmse_orientation_deg,
            "success": self.success,
            "failed": self.failed,
        }


def eval_env_config(task: str, base: EnvConfig | None = None, **scales: float) -> EnvConfig:
    """Evaluation settings: no auto-reset (the final state is read), no randomisation, optional fixed scales."""
    base = base or EnvConfig()
    return dataclasses.replace(
        base,
        task=dataclasses.replace(base.task, name=task),
        randomization=dataclasses.replace(base.randomization, enabled=False),
        auto_reset=False,
        **{k: v for k, v in scales.items() if v is not None},
    )


def fly_batch(
    controller, env_cfg: EnvConfig, seeds: Sequence[int], steps: int | None = None
) -> list[Episode]:
    """Fly one episode per seed, all robots at once."""
    steps = steps or env_cfg.episode_length
    env = AstrobeeEnv(env_cfg, num_envs=len(seeds))
    try:
        obs = env.reset(seeds=list(seeds))
        controller.reset()
        n = len(seeds)
        pos_err, ang_err = np.zeros((steps, n)), np.zeros((steps, n))
        all_obs, all_act = np.zeros((steps, n, 12)), np.zeros((steps, n, 6))
        failed = np.zeros(n, dtype=bool)
        for t in range(steps):
            action = controller(obs)
            all_obs[t], all_act[t] = obs, action
            result = env.step(action)
            obs = result.obs
            failed |= result.terminated
            pos_err[t] = result.info["position_error_m"]
            ang_err[t] = np.degrees(result.info["orientation_error_rad"])
    finally:
        env.close()
    return [
        Episode(
            env_cfg.task.name,
            int(s),
            pos_err[:, i],
            ang_err[:, i],
            all_obs[:, i],
            all_act[:, i],
            bool(failed[i]),
        )
        for i, s in enumerate(seeds)
    ]


def record_observations(
    actor,
    tasks: Sequence[str] = ("undock", "random"),
    seeds: Sequence[int] = range(5000, 5032),
    env_cfg: EnvConfig | None = None,
) -> np.ndarray:
    """(n, 12) observations that the float ``actor`` (a torch module) saw flying closed loop; for calibration."""
    import torch

    def controller(obs):
        with torch.no_grad():
            return np.clip(actor(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64), -1, 1)

    controller.reset = lambda: None
    chunks = []
    for task in tasks:
        task_seeds = seeds if task == "random" else list(seeds)[:1]
        for ep in fly_batch(controller, eval_env_config(task, env_cfg), task_seeds):
            chunks.append(ep.observations)
    return np.concatenate(chunks, axis=0)


def metric_stats(episodes: Sequence[Episode]) -> dict:
    """Mean and standard deviation of each metric over episodes, plus the success rate and the medians."""
    out = {}
    for key in ("final_position_m", "final_orientation_deg", "rmse_position_m", "rmse_orientation_deg"):
        values = np.array([getattr(e, key) for e in episodes])
        out[key] = {
            "mean": float(values.mean()),
            "sd": float(values.std()),
            "median": float(np.median(values)),
        }
    success = np.array([e.success for e in episodes], dtype=float)
    out["success_rate"] = {"mean": float(success.mean()), "sd": float(success.std())}
    return out
