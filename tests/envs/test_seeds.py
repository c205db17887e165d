"""Episode seeds: 32-bit integers, checked once (``check_seeds``) by every flight, batched or through ``fly``."""

import numpy as np
import pytest

from neuroflyer.envs import EnvError, eval_env_config
from neuroflyer.envs.episode import EpisodeRecorder
from neuroflyer.envs.seeds import HELD_OUT_SEED0, SEED_MAX, check_seeds


def test_any_sequence_of_integers_is_a_list_of_ints():
    seeds = check_seeds(np.arange(HELD_OUT_SEED0, HELD_OUT_SEED0 + 3))
    assert seeds == [100000, 100001, 100002] and all(type(s) is int for s in seeds)
    assert check_seeds(range(2)) == [0, 1] and check_seeds((SEED_MAX,)) == [SEED_MAX]
    assert check_seeds(s for s in (7, 7)) == [7, 7]  # a generator, and a goal flown twice


@pytest.mark.parametrize(
    "bad", ["12", b"12", 12, None, [1.0], [np.float64(3)], [False], [-1], [SEED_MAX + 1], []]
)
def test_what_is_not_seeds_is_one_env_error(bad):
    with pytest.raises(EnvError):
        check_seeds(bad)


def test_the_episode_recorder_checks_its_seeds_before_building_the_environment():
    with pytest.raises(EnvError, match="a seed must be an integer, got 1.7"):
        EpisodeRecorder(eval_env_config("undock"), [1.7])
