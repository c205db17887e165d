"""``fly(..., env=...)`` on a Gymnasium task for a torch actor, an SdnnPolicy and a callable; and the Lava
graph GymEnv -> Quantize -> Sdnn -> Dequantize -> GymEnv, whose actions equal ``SdnnPolicy.act``'s bit for bit
on the netx sub-process model."""

import gymnasium
import numpy as np
import pytest
import torch

import neuroflyer as nf
from neuroflyer.envs import EnvError
from neuroflyer.envs.seeds import HELD_OUT_SEED0
from neuroflyer.models.actor import ActorController
from neuroflyer.models.gym_actor import load_gym_actor, make_mlp
from neuroflyer.models.shipped import POLICIES
from neuroflyer.netx.errors import NetxError

HOPPER = POLICIES / "gym" / "hopper_ppo.pt"
SEEDS = [11, 12]


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    """The shipped Hopper actor, converted with the default recipe on 2 of its own episodes."""
    actor, _ = load_gym_actor(HOPPER)
    calibration = nf.fly(actor, env="Hopper-v4", seeds=[1000, 1001], steps=100)
    obs = np.stack([e.observations[:60] for e in calibration])
    path = nf.convert(actor, out=tmp_path_factory.mktemp("gym") / "hopper.net", calibration=obs)
    return actor, nf.SdnnPolicy.load(path)


def plain_returns(act, seeds, steps):
    out = []
    for seed in seeds:
        env = gymnasium.make("Hopper-v4")
        obs, _ = env.reset(seed=seed)
        total = 0.0
        for _ in range(steps):
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += reward
            if terminated or truncated:
                break
        out.append(total)
    return out


def test_a_torch_actor_flies_as_its_controller_does(hopper):
    actor, _ = hopper
    # One seed per flight: a float32 batch of two may round differently from a single row.
    episodes = [nf.fly(actor, env="Hopper-v4", seeds=[s], steps=80)[0] for s in SEEDS]

    def act(obs):
        return ActorController(actor)(np.asarray(obs, np.float64)[None])[0]

    np.testing.assert_allclose([e.return_ for e in episodes], plain_returns(act, SEEDS, 80), rtol=1e-12)
    assert all(np.abs(e.actions).max() <= 1.0 for e in episodes)


def test_a_callable_and_an_instance_fly_too():
    torch.manual_seed(0)
    env = gymnasium.make("Hopper-v4")
    (episode,) = nf.fly(lambda obs: np.full((len(obs), 3), 0.3), env=env, seeds=[5], steps=40)
    assert episode.return_ == pytest.approx(plain_returns(lambda obs: np.full(3, 0.3), [5], 40)[0], rel=1e-12)


def test_an_sdnn_policy_flies_its_emulator_and_reports_its_counts(hopper):
    _, policy = hopper
    sdnn = nf.fly(policy, env="Hopper-v4", seeds=SEEDS, steps=60)
    for episode in sdnn:
        assert episode.counts["sigma_delta_model"] == "chip" and "limit_violations" in episode.counts
        assert episode.length > 10 and np.isfinite(episode.return_)
        # What fly recorded is what act gives, robot by robot, on the recorded observations (integer
        # arithmetic: a batch of two and one robot alone agree exactly).
        policy.reset()
        replayed = np.array([policy.act(obs) for obs in episode.observations])
        np.testing.assert_array_equal(replayed, episode.actions)


def test_the_default_seed_is_the_first_held_out_one():
    (episode,) = nf.fly(lambda obs: np.zeros((len(obs), 3)), env="Hopper-v4", steps=2)
    assert episode.seed == HELD_OUT_SEED0 and episode.length == 2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(backend="lava-cpu"), "SdnnPolicy's netx file, not a Sequential"),
        (dict(backend="emulator"), "backend 'emulator' flies a SdnnPolicy, not a Sequential"),
        (dict(backend="pd"), r"in this process \(None, torch, emulator\) or in lava-cpu, loihi2"),
        (dict(seeds=[]), "at least one seed"),
        (dict(seeds="12"), "seeds must be a sequence of integers"),
        (dict(seeds=[1.5]), "a seed must be an integer"),
        (dict(seeds=[2**32]), "from 0 to 4294967295"),
        (dict(steps=0), "steps must be a whole number from 1 to 100000"),
        (dict(steps=10**6), "steps must be a whole number from 1 to 100000"),
        (dict(steps=2.0), "steps must be a whole number"),
        (dict(sdnn_model="netx"), "Lava options need"),
        (dict(mass_scale=1.2), "mass_scale: Astrobee flight conditions"),
    ],
)
def test_refusals_are_one_line(kwargs, message):
    torch.manual_seed(0)
    wrong = make_mlp(17, [8], 6)
    with pytest.raises(EnvError, match=message) as info:
        nf.fly(wrong, env="Hopper-v4", **{"seeds": [0], **kwargs})
    assert "\n" not in str(info.value)


def test_a_controller_is_needed():
    with pytest.raises(EnvError, match="needs a controller"):
        nf.fly(env="Hopper-v4", seeds=[0])
    with pytest.raises(EnvError, match="not a int"):
        nf.fly(42, env="Hopper-v4", seeds=[0])


def test_lava_options_are_the_policys_and_checked_before_anything_flies(hopper):
    _, policy = hopper
    assert policy.lava_options("lava-cpu", sdnn_model="netx").input_path == policy.input_path
    with pytest.raises(NetxError, match="unknown SDNN model 'bogus'"):
        nf.fly(policy, env="Hopper-v4", seeds=[0], backend="lava-cpu", sdnn_model="bogus")
    with pytest.raises(NetxError, match="CPU model; on Loihi 2"):
        nf.fly(policy, env="Hopper-v4", seeds=[0], backend="loihi2", sdnn_model="one-process")


def test_fly_leaves_the_callers_policy_mid_episode_where_it_was(hopper):
    _, policy = hopper
    (episode,) = nf.fly(policy, env="Hopper-v4", seeds=[31], steps=12)
    observations = episode.observations
    policy.reset()
    straight = np.stack([policy.act(o) for o in observations])
    policy.reset()
    first = [policy.act(o) for o in observations[:6]]
    before = repr(policy)
    assert len(nf.fly(policy, env="Hopper-v4", seeds=[32, 33], steps=5, backend="emulator")) == 2
    assert repr(policy) == before and "mid-episode, 1 robot" in before
    rest = [policy.act(o) for o in observations[6:]]  # one robot still: a batch of 2 would have been refused
    np.testing.assert_array_equal(np.stack(first + rest), straight)
    np.testing.assert_array_equal(straight, episode.actions)


def test_a_policy_of_other_sizes_is_refused(hopper):
    _, policy = hopper
    with pytest.raises(EnvError, match="17 observations and 6 actions"):
        nf.fly(policy, env="HalfCheetah-v4", seeds=[0], steps=5)


def test_the_lava_graph_equals_sdnn_policy_act_on_the_netx_model(hopper):
    _, policy = hopper
    (emulated,) = nf.fly(policy, env="Hopper-v4", seeds=[21], steps=20)
    (lava,) = nf.fly(policy, env="Hopper-v4", seeds=[21], steps=20, backend="lava-cpu", sdnn_model="netx")
    assert lava.timing["sdnn_model"] == "netx" and lava.length == emulated.length == 20
    clock = policy.codec.clock
    assert (
        clock.preroll_steps > 0 and lava.timing["steps_per_control"] == clock.steps_per_control
    )  # P exercised
    np.testing.assert_array_equal(lava.actions, emulated.actions)
    np.testing.assert_array_equal(lava.observations, emulated.observations)
    assert lava.return_ == emulated.return_
    assert np.ptp(lava.actions, axis=0).min() > 0  # every action moved: a real comparison, not a constant
    assert lava.counts["limit_violations"] == emulated.counts["limit_violations"]
    # fly's default Lava model, the SDNN in one process, flies the same episode.
    (one,) = nf.fly(policy, env=gymnasium.make("Hopper-v4"), seeds=[21], steps=20, backend="lava-cpu")
    assert one.timing["sdnn_model"] == "one-process"
    np.testing.assert_array_equal(one.actions, emulated.actions)


def test_the_graph_asks_the_files_clock(hopper):
    from neuroflyer.processes.gym_env.process import GymEnv
    from neuroflyer.processes.gym_loop import build_gym_graph

    _, policy = hopper
    graph = build_gym_graph(policy.flown(), "Hopper-v4", 0, 30, policy.lava_options("lava-cpu"))
    assert graph.env.clock is graph.clock == policy.codec.clock
    assert graph.num_steps == policy.codec.clock.episode_steps(30) == graph.clock.read_step(29)
    with pytest.raises(NetxError, match="17 observations and 6 actions"):
        build_gym_graph(policy.flown(), "HalfCheetah-v4", 0, 30)
    with pytest.raises(ValueError, match="clock must be a ControlClock"):
        GymEnv(env_id="Hopper-v4", seed=0, obs_dim=11, action_dim=3, episode_length=5, clock=4)
