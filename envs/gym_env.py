"""Gymnasium environments through the episode contract: a controller flies seeded episodes of any task.

::

    episodes = fly_gym(controller, "Hopper-v4", seeds=[0, 1, 2])       # or a gymnasium.Env instance
    episodes[0].return_, episodes[0].length, episodes[0].observations, episodes[0].actions

The controller is the project's (``neuroflyer.envs.controller``): ``reset()`` before the flight, (N, obs_dim)
observations -> (N, action_dim) actions, optionally ``episode_counts()``. One environment per seed, all
stepped in lockstep, one control step each::

    record obs (what the action is computed from) and the action
    obs, reward, terminated, truncated = env.step(clip(action, action_space))    # once per control step
    record reward, terminated, truncated; an episode that ends is no longer stepped

An ended episode's row of the batch keeps receiving its last observation, and its actions are dropped, so a
stateful controller's other rows are never disturbed. The clip is the action space's own bounds (a Box).
Each step's record is one row of ``gym_step_dtype(obs_dim, action_dim)``, a numpy structured type with named
fields, as ``neuroflyer.envs.episode.STEP_DTYPE`` is for Astrobee; the Lava environment process
(``neuroflyer.processes.gym_env``) writes the same rows into a file (``new_gym_record`` / ``read_gym_record``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from neuroflyer.envs.astrobee_env import EnvError
from neuroflyer.envs.controller import Controller


def gym_step_dtype(obs_dim: int, action_dim: int) -> np.dtype:
    """One control step of one Gymnasium episode: the observation the action was computed from, the action as
    the controller gave it, the reward of the step and whether the episode ended with it."""
    return np.dtype(
        [
            ("observation", np.float64, (obs_dim,)),
            ("action", np.float64, (action_dim,)),
            ("reward", np.float64),
            ("terminated", np.bool_),
            ("truncated", np.bool_),
            ("flown", np.bool_),
        ]
    )


@dataclass
class GymEpisode:
    """One flown Gymnasium episode: its per-step record and the figures every report uses."""

    env_id: str
    """The task's Gymnasium id (``Hopper-v4``), or the instance's class name where it has none."""
    seed: int
    """``env.reset(seed=...)``'s seed."""
    steps: np.ndarray
    """(T,) ``gym_step_dtype`` rows, one per control step flown."""
    max_steps: int = 0
    """Control steps the flight allowed; ``partial`` when it stopped before, without the episode ending."""
    timing: dict = field(default_factory=dict)
    """Wall-clock figures of the run that flew it (Lava backends)."""
    counts: dict = field(default_factory=dict)
    """Activity of the network that flew it (SDNN backends: messages, synaptic operations, limit violations)."""

    @property
    def observations(self) -> np.ndarray:
        return self.steps["observation"]

    @property
    def actions(self) -> np.ndarray:
        return self.steps["action"]

    @property
    def rewards(self) -> np.ndarray:
        return self.steps["reward"]

    @property
    def return_(self) -> float:
        """The undiscounted sum of the rewards, as Gymnasium's ``RecordEpisodeStatistics`` reports it."""
        return float(self.rewards.sum())

    @property
    def length(self) -> int:
        return len(self.steps)

    @property
    def terminated(self) -> bool:
        return bool(self.steps["terminated"].any())

    @property
    def truncated(self) -> bool:
        return bool(self.steps["truncated"].any())

    @property
    def partial(self) -> bool:
        """Stopped early: fewer control steps than allowed, and the episode did not end."""
        return self.length < self.max_steps and not (self.terminated or self.truncated)

    def summary(self) -> dict:
        return {
            "env": self.env_id,
            "seed": self.seed,
            "return": self.return_,
            "length": self.length,
            "terminated": self.terminated,
            "truncated": self.truncated,
        }


def make_env(env):
    """A Gymnasium env from an id (``gymnasium.make``) or the instance itself; ``EnvError`` in one line for an
    unknown id or an env whose spaces are not flat Boxes."""
    import gymnasium

    if isinstance(env, str):
        try:
            env = gymnasium.make(env)
        except gymnasium.error.Error as exc:
            raise EnvError(f"Gymnasium environment {env!r}: {exc}") from exc
    if not isinstance(env, gymnasium.Env):
        raise EnvError(f"env must be a Gymnasium id or a gymnasium.Env, not a {type(env).__name__}")
    spaces = gymnasium.spaces
    for name in ("observation_space", "action_space"):
        space = getattr(env, name)
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise EnvError(f"{env_name(env)}: its {name} must be a flat Box, got {space}")
    return env


def env_name(env) -> str:
    """The id of a Gymnasium env (its spec's), or its class name."""
    spec = getattr(env, "spec", None)
    return spec.id if spec is not None else type(getattr(env, "unwrapped", env)).__name__


def env_dims(env) -> tuple[int, int]:
    """(obs_dim, action_dim) of a flat-Box env."""
    return int(env.observation_space.shape[0]), int(env.action_space.shape[0])


def clip_action(env, action: np.ndarray) -> np.ndarray:
    """``action`` within the action space's bounds (where they are finite)."""
    space = env.action_space
    return np.clip(np.asarray(action, dtype=np.float64), space.low, space.high)


class GymRecorder:
    """One Gymnasium episode per seed, stepped in lockstep one control step at a time.

    Args:
        env: an id (one env is made per seed) or an instance (then only one seed: it is that env).
        seeds: one ``reset`` seed per episode.
        steps: control steps at most (default: the env's ``max_episode_steps``, else 1000).
    """

    def __init__(self, env, seeds: Sequence[int], steps: int | None = None):
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise EnvError("a Gymnasium flight needs at least one seed")
        if not isinstance(env, str) and len(self.seeds) > 1:
            raise EnvError("a gymnasium.Env instance flies one seed at a time; give its id for several")
        self.envs = [make_env(env) for _ in self.seeds] if isinstance(env, str) else [make_env(env)]
        self.name = env_name(self.envs[0])
        self.obs_dim, self.action_dim = env_dims(self.envs[0])
        spec = getattr(self.envs[0], "spec", None)
        default = spec.max_episode_steps if spec is not None and spec.max_episode_steps else 1000
        self.length = int(steps or default)
        if self.length < 1:
            raise EnvError(f"steps must be >= 1, got {steps}")
        self.obs = np.stack(
            [np.asarray(e.reset(seed=s)[0], np.float64) for e, s in zip(self.envs, self.seeds, strict=True)]
        )
        """(N, obs_dim) the observation the next action is computed from (an ended episode's last)."""
        self.record = np.zeros((self.length, len(self.seeds)), dtype=gym_step_dtype(*env_dims(self.envs[0])))
        self.flown = np.zeros(len(self.seeds), dtype=np.int64)
        """Control steps each episode has recorded."""
        self.ended = np.zeros(len(self.seeds), dtype=bool)
        self.t = 0

    @property
    def done(self) -> bool:
        return self.t >= self.length or bool(self.ended.all())

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Apply (N, action_dim) actions to the episodes still flying; returns the next observations."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (len(self.seeds), self.action_dim):
            raise EnvError(
                f"{self.name}: actions must be ({len(self.seeds)}, {self.action_dim}), got {actions.shape}"
            )
        if not np.isfinite(actions).all():
            raise EnvError(f"{self.name}: actions must be finite, got {actions[~np.isfinite(actions)][:3]}")
        for i, env in enumerate(self.envs):
            if self.ended[i]:
                continue
            row = self.record[self.t, i]
            row["observation"], row["action"], row["flown"] = self.obs[i], actions[i], True
            obs, reward, terminated, truncated, _ = env.step(clip_action(env, actions[i]))
            row["reward"], row["terminated"], row["truncated"] = reward, terminated, truncated
            self.obs[i] = obs
            self.flown[i] += 1
            self.ended[i] = terminated or truncated
        self.t += 1
        return self.obs

    def episodes(self) -> list[GymEpisode]:
        return [
            GymEpisode(self.name, seed, self.record[: self.flown[i], i].copy(), max_steps=self.length)
            for i, seed in enumerate(self.seeds)
        ]

    def close(self, instance_owned: bool = True) -> None:
        if instance_owned:
            for env in self.envs:
                env.close()


def fly_gym(
    controller: Controller | Callable[[np.ndarray], np.ndarray],
    env,
    seeds: Sequence[int],
    steps: int | None = None,
) -> list[GymEpisode]:
    """Fly one episode per seed on a Gymnasium task (an id, or one instance for one seed) and return them.

    Raises:
        EnvError: an unknown id, spaces that are not flat Boxes, bad actions. Whatever stops the flight (Ctrl-C
            included) carries the episodes flown so far as ``episodes``.
    """
    recorder = GymRecorder(env, seeds, steps)
    try:
        getattr(controller, "reset", lambda: None)()
        while not recorder.done:
            recorder.step(controller(recorder.obs.copy()))
        return _with_counts(recorder.episodes(), controller)
    except BaseException as exc:
        if not getattr(exc, "episodes", None):
            exc.episodes = recorder.episodes()
            with contextlib.suppress(Exception):
                _with_counts(exc.episodes, controller)
        raise
    finally:
        recorder.close(instance_owned=isinstance(env, str))


def _with_counts(episodes: list[GymEpisode], controller) -> list[GymEpisode]:
    per_robot = getattr(controller, "episode_counts", list)()
    for episode, counts in zip(episodes, per_robot, strict=False):
        episode.counts.update(counts)
    return episodes


def stacked_observations(episodes: Sequence[GymEpisode]) -> np.ndarray:
    """(episodes, steps, obs_dim): each episode's observations, the shorter ones held at their last (a held
    input changes nothing, so it adds no per-step change and no state beyond the episode's own): the
    calibration ``convert`` takes, whose episode boundaries no per-step change is counted across."""
    length = max(e.length for e in episodes)
    return np.stack(
        [
            np.concatenate([e.observations, np.repeat(e.observations[-1:], length - e.length, 0)])
            for e in episodes
        ]
    )


def new_gym_record(path: str, length: int, obs_dim: int, action_dim: int) -> None:
    """A zeroed record file of ``length`` rows (``flown`` False) for one episode (see ``read_gym_record``)."""
    record = np.lib.format.open_memmap(
        path, mode="w+", dtype=gym_step_dtype(obs_dim, action_dim), shape=(length,)
    )
    record.flush()
    del record


def read_gym_record(path: str, env_id: str, seed: int) -> GymEpisode | None:
    """The episode in a one-episode record file (its ``flown`` rows), or None if unreadable."""
    try:
        rows = np.load(path)
    except (OSError, ValueError):
        return None
    flown = int(np.count_nonzero(rows["flown"]))
    return GymEpisode(env_id, seed, rows[:flown].copy(), max_steps=len(rows))
