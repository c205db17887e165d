"""The Gymnasium adapter: ``fly_gym`` gives what a plain Gymnasium loop gives, episode by episode."""

import gymnasium
import numpy as np
import pytest

from neuroflyer.envs import EnvError
from neuroflyer.envs.gym_env import (
    GymEpisode,
    fly_gym,
    gym_step_dtype,
    new_gym_record,
    read_gym_record,
)

ENV = "Hopper-v4"


class LinearController:
    """A fixed linear law, obs -> tanh(W obs + b): deterministic, varied, and stateless."""

    def __init__(self, obs_dim=11, action_dim=3, seed=0):
        rng = np.random.default_rng(seed)
        self.w = rng.normal(0, 0.15, (action_dim, obs_dim))
        self.b = rng.normal(0, 0.2, action_dim)
        self.resets = 0

    def reset(self):
        self.resets += 1

    def __call__(self, obs):
        # Row by row: a batched product may round differently from a single row's, which is no adapter's doing.
        return np.array([np.tanh(self.w @ o + self.b) for o in obs])


def plain_loop(controller, seed, steps):
    """Gymnasium as its documentation flies it, one env, one action at a time."""
    env = gymnasium.make(ENV)
    obs, _ = env.reset(seed=seed)
    total, observations, actions = 0.0, [], []
    for _ in range(steps):
        action = controller(np.asarray(obs, np.float64)[None])[0]
        observations.append(obs)
        actions.append(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            break
    env.close()
    return total, np.array(observations), np.array(actions)


def test_fly_gym_returns_the_plain_loops_return_for_each_seed():
    ctl = LinearController(seed=2)
    episodes = fly_gym(ctl, ENV, seeds=[3, 4, 5], steps=300)
    assert ctl.resets == 1 and [e.seed for e in episodes] == [3, 4, 5]
    for episode in episodes:
        expected, observations, actions = plain_loop(ctl, episode.seed, 300)
        assert isinstance(episode, GymEpisode)
        assert episode.return_ == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert episode.length == len(observations)
        np.testing.assert_array_equal(episode.observations, observations)
        np.testing.assert_array_equal(episode.actions, actions)
    # This law makes the hopper fall: the episodes end at different steps, each stopped where it ended.
    assert all(e.terminated and not e.partial for e in episodes)
    assert len({e.length for e in episodes}) > 1


def test_an_instance_flies_one_seed_and_is_left_open():
    env = gymnasium.make(ENV)
    ctl = LinearController(seed=1)
    (episode,) = fly_gym(ctl, env, seeds=[7], steps=50)
    expected, _, _ = plain_loop(ctl, 7, 50)
    assert episode.return_ == pytest.approx(expected, rel=1e-12)
    assert episode.env_id == ENV
    env.reset(seed=0)  # still usable: the caller owns it
    with pytest.raises(EnvError, match="one seed at a time"):
        fly_gym(ctl, env, seeds=[1, 2])


def test_a_truncated_episode_is_full_length_and_not_partial():
    (episode,) = fly_gym(lambda obs: np.zeros((len(obs), 6)), "HalfCheetah-v4", seeds=[0], steps=None)
    assert episode.length == 1000 and episode.truncated and not episode.terminated and not episode.partial
    (short,) = fly_gym(lambda obs: np.zeros((len(obs), 6)), "HalfCheetah-v4", seeds=[0], steps=10)
    assert short.length == 10 and not short.partial  # as long as the flight allowed
    assert short.return_ == pytest.approx(episode.rewards[:10].sum())


@pytest.mark.parametrize(
    ("env", "seeds", "message"),
    [
        ("NoSuchTask-v0", [0], "Gymnasium environment 'NoSuchTask-v0'"),
        (ENV, [], "at least one seed"),
        ("CartPole-v1", [0], "action_space must be a flat Box"),
        (3, [0], "Gymnasium id or a gymnasium.Env"),
    ],
)
def test_bad_environments_are_refused_in_one_line(env, seeds, message):
    with pytest.raises(EnvError, match=message):
        fly_gym(LinearController(), env, seeds=seeds)


def test_bad_actions_are_refused_and_the_flight_so_far_is_kept():
    calls = []

    def breaks_at_third(obs):
        calls.append(1)
        return np.full((len(obs), 3), np.nan if len(calls) == 3 else 0.0)

    with pytest.raises(EnvError, match="finite") as info:
        fly_gym(breaks_at_third, ENV, seeds=[0, 1], steps=10)
    assert [(e.length, e.partial) for e in info.value.episodes] == [(2, True), (2, True)]


def test_a_record_file_reads_back_its_flown_rows(tmp_path):
    path = str(tmp_path / "record.npy")
    new_gym_record(path, 5, 11, 3)
    rows = np.load(path, mmap_mode="r+")
    assert rows.dtype == gym_step_dtype(11, 3)
    rows[0]["reward"], rows[0]["flown"] = 1.5, True
    rows[1]["reward"], rows[1]["flown"] = 2.0, True
    rows.flush()
    episode = read_gym_record(path, ENV, 9)
    assert episode.length == 2 and episode.return_ == 3.5 and episode.partial
    assert read_gym_record(str(tmp_path / "missing.npy"), ENV, 9) is None


def test_stacked_observations_hold_each_shorter_episode_at_its_last():
    from neuroflyer.envs.gym_env import stacked_observations

    episodes = fly_gym(LinearController(seed=2), ENV, seeds=[3, 4], steps=300)
    stacked = stacked_observations(episodes)
    longest = max(e.length for e in episodes)
    assert stacked.shape == (2, longest, 11)
    for row, episode in zip(stacked, episodes, strict=True):
        np.testing.assert_array_equal(row[: episode.length], episode.observations)
        assert (row[episode.length :] == episode.observations[-1]).all()
