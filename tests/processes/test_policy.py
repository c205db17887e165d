"""``SdnnPolicy``: the emulator behind the public face acts as the backends' controller does, keeps one batch
per episode, refuses what it cannot feed, and flies through ``fly``."""

import numpy as np
import pytest

import neuroflyer as nf
from neuroflyer.envs import EnvError
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.errors import NetxError


@pytest.fixture(scope="module")
def observations():
    """Observations the shipped SDNN meets: an undock flight of the ANN, every control step."""
    return nf.fly(nf.load_actor(), task="undock", seeds=[100000], steps=30)[0].observations


def test_act_is_the_backend_controller_step_for_step(observations):
    policy = nf.SdnnPolicy.load()
    reference = EmulatorController.from_file(nf.SHIPPED_SDNN)
    reference.reset()
    mine = np.stack([policy.act(o) for o in observations])
    theirs = np.concatenate([reference(o[None]) for o in observations])
    np.testing.assert_array_equal(mine, theirs)
    assert np.ptp(mine, axis=0).max() > 0.05, "a constant action would make the comparison vacuous"


def test_reset_starts_the_episode_again(observations):
    policy = nf.SdnnPolicy.load()
    first = np.stack([policy.act(o) for o in observations[:5]])
    policy.reset()
    again = np.stack([policy.act(o) for o in observations[:5]])
    np.testing.assert_array_equal(first, again)


def test_a_batch_is_fixed_within_an_episode(observations):
    policy = nf.SdnnPolicy.load()
    both = policy.act(observations[:2])
    assert both.shape == (2, policy.action_dim)
    with pytest.raises(NetxError, match="reset"):
        policy.act(observations[0])
    policy.reset()
    assert policy.act(observations[0]).shape == (policy.action_dim,)


def test_bad_input_is_one_clear_error(tmp_path):
    policy = nf.SdnnPolicy.load()
    with pytest.raises(NetxError, match=r"act takes \(12,\)"):
        policy.act(np.zeros(5))
    with pytest.raises(NetxError, match="finite observations"):
        policy.act(np.full(12, np.nan))
    with pytest.raises(NetxError, match="does not exist"):
        nf.SdnnPolicy.load(tmp_path / "missing.net")
    with pytest.raises(EnvError, match="task"):
        nf.fly(policy, task="dock", seeds=[0])
    with pytest.raises(EnvError, match="SdnnPolicy"):
        nf.fly(nf.load_actor(), task="undock", seeds=[0], backend="lava-cpu")


def test_fly_flies_a_policy_as_the_emulator_backend_does():
    from neuroflyer.envs import eval_env_config
    from neuroflyer.processes.backends import fly_episodes

    mine = nf.fly(nf.SdnnPolicy.load(), task="random", seeds=[100001, 100002], steps=15)
    cfg = eval_env_config("random", episode_length=15)
    theirs = fly_episodes("emulator", cfg, [100001, 100002])
    for a, b in zip(mine, theirs, strict=True):
        np.testing.assert_array_equal(a.actions, b.actions)
        assert a.counts["limit_violations"] == b.counts["limit_violations"]


@pytest.mark.parametrize(
    "obs, message",
    [
        (np.zeros((0, 12)), r"with B >= 1, got \(0, 12\)"),
        (np.zeros(12) + 1e-3j, "act takes real numbers, got complex128"),  # the imaginary part would be lost
        (["0.1"] * 12, "act takes real numbers, got <U3"),
        ([[0.0] * 12, [0.0] * 11], "act takes an array of numbers"),
        (None, "act takes real numbers, got object"),
    ],
)
def test_observations_act_cannot_use_are_one_netx_line(obs, message):
    policy = nf.SdnnPolicy.load()
    with pytest.raises(NetxError, match=message) as info:
        policy.act(obs)
    assert "\n" not in str(info.value)
    assert policy.act(np.zeros(12)).shape == (6,), "a refused call must not start the episode"


def test_an_unknown_lava_backend_is_one_netx_line():
    with pytest.raises(NetxError, match="unknown Lava backend 'bogus'; choose one of lava-cpu, loihi2"):
        nf.SdnnPolicy.load().lava_processes("bogus")


def test_repr_names_the_file_sizes_codec_and_episode(observations):
    policy = nf.SdnnPolicy.load(input_path="netx")
    fresh = repr(policy)
    assert fresh == (
        f"SdnnPolicy({str(nf.SHIPPED_SDNN)!r}, 12-64-64-6, K={policy.codec.steps_per_control}, "
        "input_path='netx', sigma_delta='chip'; fresh episode)"
    )
    policy.act(observations[:3])
    assert repr(policy).endswith("; mid-episode, 3 robot(s))")
    policy.reset()
    assert repr(policy) == fresh


def test_activity_is_the_emulators_counts_since_reset(observations):
    policy = nf.SdnnPolicy.load()
    with pytest.raises(NetxError, match="act"):
        policy.activity()
    for o in observations[:10]:
        policy.act(o)
    mine = policy.activity()
    reference = EmulatorController.from_file(nf.SHIPPED_SDNN, input_path="host")
    reference.reset()
    for o in observations[:10]:
        reference(o[None])
    theirs = reference.emulator.counts()
    assert mine.names == theirs.names == ["dense1", "dense2", "output"]
    np.testing.assert_array_equal(mine.synops, theirs.synops)
    assert 0 < mine.synops_fraction < 1  # sparse, and not silent
