import json

import pytest

from neuroflyer.train.config import TrainConfig


def test_config_round_trips_through_json():
    cfg = TrainConfig(seed=7, num_envs=64)
    again = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


def test_unknown_keys_are_refused():
    d = TrainConfig().to_dict()
    d["algorithm"]["lerning_rate"] = 1.0
    with pytest.raises(ValueError, match="lerning_rate"):
        TrainConfig.from_dict(d)


def test_rsl_rl_dict_is_fresh_each_time():
    cfg = TrainConfig()
    first = cfg.to_rsl_rl()
    first["policy"].pop("class_name")
    assert cfg.to_rsl_rl()["policy"]["class_name"] == "ActorCritic"
    assert cfg.to_rsl_rl()["policy"]["actor_hidden_dims"] == [64, 64]
