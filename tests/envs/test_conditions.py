"""Flight conditions: action delay, actuator lag, sensor noise, centre-of-mass offset, initial velocities."""

import dataclasses
from pathlib import Path

import ideal_robot_flights as ideal
import mujoco
import numpy as np
import pytest

from neuroflyer.envs import AstrobeeEnv, EnvConfig, RandomizationConfig, eval_env_config
from neuroflyer.envs.actuation import ASTROBEE_ACTUATOR_TAU_S
from neuroflyer.envs.conditions import VELOCITY_NOISE_PER_S
from neuroflyer.envs.episode import EpisodeRecorder, fly
from neuroflyer.envs.robot import INERTIA_KGM2, ISS_COM_OFFSET_M, MASS_KG, MAX_FORCE_N, RobotConfig, mjcf
from neuroflyer.envs.stress import combined_conditions
from neuroflyer.errors import ConfigError
from neuroflyer.models.pd import PDController

ZERO_CONDITIONS = dict(
    action_delay=0,
    obs_noise_position=0.0,
    obs_noise_attitude_deg=0.0,
    actuator_tau=0.0,
    com_offset=(0.0, 0.0, 0.0),
    init_lin_vel=0.0,
    init_ang_vel=0.0,
)


def test_the_ideal_robot_flies_as_before():
    """With every condition given as zero, the ideal robot flies as it did before the conditions existed (a
    record of that code's flights, compared with the tolerance ``ideal_robot_flights`` states)."""
    assert EnvConfig() == EnvConfig(**ZERO_CONDITIONS)  # the defaults are the ideal robot
    with np.load(Path(__file__).parent / "data" / ideal.RECORD) as record:
        before = {name: record[name] for name in record.files}
    now = ideal.flights(**ZERO_CONDITIONS)
    assert sorted(now) == sorted(before)
    for name, value in before.items():
        if value.dtype == bool:
            np.testing.assert_array_equal(now[name], value, err_msg=name)
        else:
            np.testing.assert_allclose(now[name], value, rtol=ideal.RTOL, atol=ideal.ATOL, err_msg=name)


def test_the_record_comparison_sees_a_condition_far_below_any_flown():
    """A micrometre of sensor noise already leaves the tolerance: the comparison above can fail."""
    with np.load(Path(__file__).parent / "data" / ideal.RECORD) as record:
        before = record["default/obs"]
    noisy = ideal.open_loop(EnvConfig(obs_noise_position=1e-6))["obs"]
    assert not np.allclose(noisy, before, rtol=ideal.RTOL, atol=ideal.ATOL)


def _open_loop(cfg: EnvConfig, actions: np.ndarray, seeds):
    """Fly ``actions`` (T, N, 6); returns the delayed commands, lag outputs, observations and states per step."""
    env = AstrobeeEnv(dataclasses.replace(cfg, auto_reset=False), num_envs=len(seeds))
    obs = [env.reset(seeds=seeds)]
    delayed, output, states = [], [], []
    for a in actions:
        r = env.step(a)
        delayed.append(r.info["delayed_action"].copy())
        output.append(r.info["actuator_output"].copy())
        obs.append(r.obs)
        states.append(env._state[:, 1:].copy())
    return np.array(delayed), np.array(output), np.array(obs), np.array(states)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_a_delay_of_n_shifts_the_applied_actions_by_n(n):
    actions = np.random.default_rng(5).uniform(-1, 1, (40, 2, 6))
    seeds = [21, 22]
    d0, _, _, s0 = _open_loop(EnvConfig(), actions, seeds)
    dn, _, _, sn = _open_loop(EnvConfig(action_delay=n), actions, seeds)
    np.testing.assert_array_equal(d0, actions)
    np.testing.assert_array_equal(dn[:n], 0.0)
    np.testing.assert_array_equal(dn[n:], actions[:-n])
    # At rest with the fans off for n steps, the delayed flight is the undelayed one n steps later.
    np.testing.assert_array_equal(sn[n:], s0[:-n])


def test_randomised_delays_follow_each_robot_and_match_a_single_robot():
    cfg = EnvConfig(
        randomization=RandomizationConfig(enabled=True, action_delay_range=(0, 2)), auto_reset=False
    )
    seeds = list(range(30, 42))
    actions = np.random.default_rng(6).uniform(-1, 1, (12, len(seeds), 6))
    env = AstrobeeEnv(cfg, num_envs=len(seeds))
    env.reset(seeds=seeds)
    delays = np.array([c.action_delay for c in env.conditions])
    assert set(delays) == {0, 1, 2}
    delayed, _, _, states = _open_loop(cfg, actions, seeds)
    for i, d in enumerate(delays):
        np.testing.assert_array_equal(delayed[d:, i], actions[: len(actions) - d, i])
        _, _, _, alone = _open_loop(cfg, actions[:, i : i + 1], [seeds[i]])
        np.testing.assert_array_equal(alone[:, 0], states[:, i])


def test_noise_with_a_fixed_seed_is_reproducible_and_leaves_the_true_state_alone():
    cfg = EnvConfig(obs_noise_position=0.005, obs_noise_attitude_deg=0.5)
    actions = np.random.default_rng(8).uniform(-1, 1, (30, 3, 6))
    _, _, obs_a, states_a = _open_loop(cfg, actions, [1, 2, 3])
    _, _, obs_b, states_b = _open_loop(cfg, actions, [1, 2, 3])
    _, _, obs_c, _ = _open_loop(cfg, actions, [4, 5, 6])
    _, _, obs_clean, states_clean = _open_loop(EnvConfig(), actions, [1, 2, 3])
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.allclose(obs_a, obs_c)
    assert not np.allclose(obs_a, obs_clean)
    np.testing.assert_array_equal(states_a, states_clean)  # open loop: noise only reaches the observation
    # A robot alone (the Lava environment process) sees the noise it sees in a batch.
    _, _, obs_alone, _ = _open_loop(cfg, actions[:, 1:2], [2])
    np.testing.assert_array_equal(obs_alone[:, 0], obs_a[:, 1])


def test_noise_has_its_standard_deviations_and_the_matching_velocity_noise():
    pos, att_deg = 0.01, 1.0
    cfg = EnvConfig(obs_noise_position=pos, obs_noise_attitude_deg=att_deg, auto_reset=False)
    env = AstrobeeEnv(cfg, num_envs=300, seed=0)
    env.goal_pos[:] = 0.0  # at rest at the goal the true observation is zero: what is seen is the noise
    env.goal_quat[:] = [1.0, 0, 0, 0]
    seen = [env.observe()] + [env.step(np.zeros((300, 6))).obs for _ in range(19)]
    noise = np.concatenate(seen) * cfg.observation.vector()
    att = np.radians(att_deg)
    expected = np.repeat([VELOCITY_NOISE_PER_S * pos, VELOCITY_NOISE_PER_S * att, pos, att], 3)
    np.testing.assert_allclose(noise.std(axis=0), expected, rtol=0.05)
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=0.1 * expected.max())
    explicit = AstrobeeEnv(dataclasses.replace(cfg, obs_noise_lin_vel=0.0, obs_noise_ang_vel=0.0), 50)
    np.testing.assert_array_equal(explicit.observe()[:, :6], 0.0)  # at rest, no velocity noise asked for


@pytest.mark.parametrize("tau", [0.1, 0.25, ASTROBEE_ACTUATOR_TAU_S])
def test_the_lag_step_response_has_its_time_constant(tau):
    cfg = EnvConfig(actuator_tau=tau)
    steps = 20
    actions = np.tile([1.0, 0, 0, 0, 0, 0], (steps, 1, 1))
    _, output, _, states = _open_loop(cfg, actions, [0])
    t = cfg.control_dt * np.arange(1, steps + 1)
    np.testing.assert_allclose(output[:, 0, 0], 1.0 - np.exp(-t / tau), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(output[:, 0, 1:], 0.0)
    # The time constant read back from the response, -t / ln(1 - y), is tau at every step it is resolvable.
    y = output[:, 0, 0]
    resolvable = 1.0 - y > 1e-6
    np.testing.assert_allclose(-t[resolvable] / np.log1p(-y[resolvable]), tau, rtol=1e-5)
    # The body feels the lagged force: v = F/m (t - tau (1 - exp(-t/tau))) at every control step.
    v = states[:, 0, 7]
    expected = MAX_FORCE_N[0] / MASS_KG * (t - tau * (1.0 - np.exp(-t / tau)))
    np.testing.assert_allclose(v, expected, rtol=1e-10)


def test_the_com_offset_couples_force_into_torque_through_its_lever_arm():
    c = np.array(ISS_COM_OFFSET_M) * 10  # larger, so the coupling is well above round-off
    cfg = EnvConfig(com_offset=tuple(c), decimation=1, auto_reset=False)
    env = AstrobeeEnv(cfg, num_envs=1)
    action = np.array([[1.0, -0.5, 0.7, 0, 0, 0]])
    env.step(action)
    force = action[0, :3] * MAX_FORCE_N
    # The force acts at the geometric centre, -c from the centre of mass: torque (-c) x F about it.
    torque = np.cross(-c, force)
    alpha = torque / np.array(INERTIA_KGM2)
    dt = cfg.robot.physics_dt
    np.testing.assert_allclose(env.qvel[0, 3:], alpha * dt, rtol=1e-9)
    # And the geometric centre (the body frame, what the position is of) moves as rigid-body kinematics says.
    np.testing.assert_allclose(env.qvel[0, :3], (force / MASS_KG + np.cross(alpha, -c)) * dt, rtol=1e-9)
    ideal = AstrobeeEnv(dataclasses.replace(cfg, com_offset=(0.0, 0.0, 0.0)), num_envs=1)
    ideal.step(action)
    np.testing.assert_array_equal(ideal.qvel[0, 3:], 0.0)


def test_randomised_com_offsets_fly_as_a_model_compiled_with_them():
    cfg = EnvConfig(randomization=RandomizationConfig(enabled=True, com_offset=0.005), auto_reset=False)
    env = AstrobeeEnv(cfg, num_envs=3)
    env.reset(seeds=[7, 8, 9])
    action = np.array([[0.8, -0.6, 0.4, 0.3, -0.2, 0.1]])
    for _ in range(10):
        env.step(np.repeat(action, 3, axis=0))
    for i in range(3):
        dyn = env.dynamics[i]
        assert 0 < max(abs(x) for x in dyn.com_offset) <= 0.005
        robot = RobotConfig()
        model = mujoco.MjModel.from_xml_string(mjcf(robot, com_offset=dyn.com_offset))
        model.body_mass[1] *= dyn.mass
        model.body_inertia[1] *= dyn.inertia
        model.actuator_gear[:] *= dyn.thrust
        data = mujoco.MjData(model)
        mujoco.mj_setConst(model, data)
        data.ctrl[:] = action[0]
        mujoco.mj_step(model, data, nstep=10 * cfg.decimation)
        np.testing.assert_allclose(env.qvel[i], data.qvel, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose(env.qpos[i], data.qpos, rtol=1e-9, atol=1e-11)


def test_initial_velocities_stay_within_their_bounds_and_follow_the_seed():
    cfg = EnvConfig(init_lin_vel=0.05, init_ang_vel=0.02, auto_reset=False)
    env = AstrobeeEnv(cfg, num_envs=200)
    env.reset(seeds=range(200))
    lin, ang = env.qvel[:, :3], env.qvel[:, 3:]
    assert np.abs(lin).max() <= 0.05 and np.abs(lin).max() > 0.045
    assert np.abs(ang).max() <= 0.02 and np.abs(ang).max() > 0.018
    again = AstrobeeEnv(cfg, num_envs=2)
    again.reset(seeds=[5, 6])
    np.testing.assert_array_equal(again.qvel, env.qvel[5:7])
    plain = AstrobeeEnv(EnvConfig(auto_reset=False), num_envs=2)
    plain.reset(seeds=[5, 6])
    np.testing.assert_array_equal(plain.goal_pos, again.goal_pos)  # conditions never move a seed's goal


def test_an_episode_with_every_condition_flies_the_same_alone_as_in_a_batch():
    cfg = eval_env_config("random", **combined_conditions(), episode_length=40)
    batch = fly(PDController(cfg), cfg, [100000, 100001, 100002])
    recorder = EpisodeRecorder(cfg, [100001])  # what the Lava environment process runs
    pd = PDController(cfg)
    while not recorder.done:
        recorder.step(pd(recorder.obs))
    alone = recorder.episodes()[0]
    np.testing.assert_array_equal(alone.steps, batch[1].steps)


@pytest.mark.parametrize(
    "bad",
    [
        dict(action_delay=-1),
        dict(action_delay=1.5),
        dict(action_delay=200),
        dict(action_delay=10, episode_length=10),
        dict(obs_noise_position=-0.001),
        dict(obs_noise_attitude_deg=-1.0),
        dict(obs_noise_lin_vel=-0.1),
        dict(actuator_tau=-0.1),
        dict(actuator_tau=float("nan")),
        dict(init_lin_vel=-0.05),
        dict(com_offset=(0.01, 0.0)),
        dict(com_offset=(0.2, 0.0, 0.0)),
        dict(thrust_scale=0.0),
    ],
)
def test_conditions_that_cannot_be_flown_are_refused(bad):
    with pytest.raises(ConfigError):
        EnvConfig(**bad)


@pytest.mark.parametrize(
    "bad",
    [
        dict(actuator_tau_range=(0.1, 0.05)),
        dict(obs_noise_position_range=(-0.01, 0.01)),
        dict(action_delay_range=(0, 1.5)),
        dict(com_offset=-0.01),
        dict(mass_range=(0.0, 1.2)),
    ],
)
def test_randomisation_ranges_that_cannot_be_drawn_are_refused(bad):
    with pytest.raises(ConfigError):
        RandomizationConfig(**bad)
    with pytest.raises(ConfigError):
        EnvConfig(randomization=RandomizationConfig(enabled=True, action_delay_range=(0, 200)))
