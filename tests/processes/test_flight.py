"""``fly``: the command line's backend names, held-out seeds by default, the caller's policy left where it was,
and every argument it cannot fly refused in one neuroflyer line before anything is allocated."""

import numpy as np
import pytest

import neuroflyer as nf
from neuroflyer.envs import EnvError, eval_env_config
from neuroflyer.envs import fly as fly_batched
from neuroflyer.envs.seeds import HELD_OUT_SEED0

STEPS = 5


@pytest.fixture(scope="module")
def observations():
    """Observations the shipped SDNN meets: an undock flight of the ANN."""
    return nf.fly(nf.load_actor(), steps=12)[0].observations


def _actions(episodes):
    return [e.actions for e in episodes]


def test_the_batched_backends_by_their_command_line_names():
    from neuroflyer.models.pd import PDController

    policy, actor, seeds = nf.SdnnPolicy.load(), nf.load_actor(), [100001, 100002]
    plain = _actions(nf.fly(policy, "random", seeds, steps=STEPS))
    np.testing.assert_array_equal(
        plain, _actions(nf.fly(policy, "random", seeds, steps=STEPS, backend="emulator"))
    )
    np.testing.assert_array_equal(
        plain, _actions(nf.fly(None, "random", seeds, steps=STEPS, backend="emulator"))
    )
    torch_plain = _actions(nf.fly(actor, "random", seeds, steps=STEPS))
    np.testing.assert_array_equal(
        torch_plain, _actions(nf.fly(backend="torch", task="random", seeds=seeds, steps=STEPS))
    )
    cfg = eval_env_config("random", episode_length=STEPS, mass_scale=1.2)
    pd = _actions(fly_batched(PDController(cfg), cfg, seeds))
    np.testing.assert_array_equal(
        pd, _actions(nf.fly(backend="pd", task="random", seeds=seeds, steps=STEPS, mass_scale=1.2))
    )
    assert not np.array_equal(plain, torch_plain), "two controllers flying alike would make this vacuous"


def test_a_backend_flies_only_its_kind_of_controller():
    with pytest.raises(EnvError, match="backend 'emulator' flies a SdnnPolicy, not a Sequential"):
        nf.fly(nf.load_actor(), backend="emulator", steps=STEPS)
    with pytest.raises(EnvError, match="backend 'torch' flies a Module, not a SdnnPolicy"):
        nf.fly(nf.SdnnPolicy.load(), backend="torch", steps=STEPS)
    with pytest.raises(EnvError, match=r"\(None, pd, torch, emulator\) or in lava-cpu, loihi2"):
        nf.fly(nf.SdnnPolicy.load(), backend="bogus")
    with pytest.raises(EnvError, match="needs a controller"):
        nf.fly()


def test_the_default_seed_is_the_first_held_out_goal():
    from neuroflyer.apps.study_units import StudySettings

    assert nf.fly(nf.load_actor(), steps=2)[0].seed == HELD_OUT_SEED0 == StudySettings(out=None).seed_offset


def test_fly_leaves_the_callers_policy_mid_episode_where_it_was(observations):
    reference = nf.SdnnPolicy.load()
    straight = np.stack([reference.act(o) for o in observations])
    policy = nf.SdnnPolicy.load()
    first = [policy.act(o) for o in observations[:6]]
    before = repr(policy)
    flown = nf.fly(policy, "random", [100003, 100004, 100005], steps=STEPS)
    assert len(flown) == 3 and repr(policy) == before and "mid-episode, 1 robot" in before
    rest = [policy.act(o) for o in observations[6:]]  # one robot still: a batch of 3 would have been refused
    np.testing.assert_array_equal(np.stack(first + rest), straight)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(seeds="12"), "seeds must be a sequence of integers"),
        (dict(seeds=12), "seeds must be a sequence of integers"),
        (dict(seeds=[1.7]), r"a seed must be an integer, got 1.7 \(float\)"),
        (dict(seeds=[True]), "a seed must be an integer"),
        (dict(seeds=[-1]), r"from 0 to 4294967295 \(32 bits\), got -1"),
        (dict(seeds=[2**32]), "got 4294967296"),
        (dict(seeds=[]), "at least one seed"),
        (dict(steps=10**9), "steps must be a whole number from 1 to 100000, got 1000000000"),
        (dict(steps=0), "steps must be a whole number"),
        (dict(steps=2.5), "steps must be a whole number"),
        (dict(mass_scal=1.1), "'mass_scal' is no flight condition; the conditions are robot, observation"),
        (dict(episode_length=10), "with steps="),
        (dict(task="dock"), "task 'dock' is unknown"),
    ],
)
def test_arguments_fly_cannot_use_are_one_neuroflyer_line(kwargs, message):
    with pytest.raises(EnvError, match=message) as info:
        nf.fly(nf.SdnnPolicy.load(), **kwargs)
    assert isinstance(info.value, nf.NeuroflyerError) and "\n" not in str(info.value)


@pytest.mark.parametrize(
    "controller, message",
    [
        (lambda obs: np.zeros((len(obs), 5)), r"action has shape \(2, 5\), expected \(2, 6\)"),
        (lambda obs: np.zeros((3, 6)), r"action has shape \(3, 6\), expected \(2, 6\)"),
        (lambda obs: np.zeros(6), r"action has shape \(6,\), expected \(2, 6\)"),
        (lambda obs: np.zeros((len(obs), 6)) + 1j, "action must be real numbers, got complex128"),
        (lambda obs: "left", "action must be real numbers"),
        (lambda obs: None, "action must be real numbers, got object"),
        (42, "needs a controller that maps observations to actions, not a int"),
    ],
)
def test_a_controller_that_gives_no_actions_is_one_neuroflyer_line(controller, message):
    with pytest.raises(EnvError, match=message) as info:
        nf.fly(controller, seeds=[100000, 100001], steps=STEPS)
    assert "\n" not in str(info.value)
