import dataclasses

import numpy as np
import pytest

from neuroflyer.envs import AstrobeeEnv, EnvConfig, EnvError, RandomizationConfig, TaskConfig
from neuroflyer.envs.robot import MASS_KG, MAX_FORCE_N, build_model


def make_env(n=4, **kw):
    return AstrobeeEnv(EnvConfig(auto_reset=False, **kw), num_envs=n, seed=0)


def test_model_has_astrobee_mass_inertia_and_fan_limits():
    m = build_model()
    assert m.nu == 6
    np.testing.assert_allclose(m.body_mass[1], MASS_KG)
    np.testing.assert_allclose(m.body_inertia[1], [0.153427995, 0.14271405, 0.162302759])
    np.testing.assert_allclose(
        np.diag(m.actuator_gear[:, :6]), [*MAX_FORCE_N, *(f / 10 for f in MAX_FORCE_N)]
    )
    np.testing.assert_allclose(m.opt.gravity, 0.0)
    np.testing.assert_allclose(m.actuator_ctrlrange, np.tile([-1.0, 1.0], (6, 1)))


def test_shapes_and_start_at_rest():
    env = make_env()
    obs = env.reset(seeds=[0, 1, 2, 3])
    assert obs.shape == (4, 12)
    np.testing.assert_array_equal(obs[:, :6], 0.0)
    r = env.step(np.zeros((4, 6)))
    assert r.obs.shape == (4, 12) and r.reward.shape == (4,)
    assert r.terminated.dtype == bool and r.truncated.shape == (4,)


def test_body_frame_force_after_yaw_moves_along_world_y():
    env = make_env(n=1)
    env._state[0, 4:8] = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]  # 90 degrees of yaw
    for _ in range(10):
        env.step(np.array([[1.0, 0, 0, 0, 0, 0]]))
    v = env.qvel[0, :3]
    expected = MAX_FORCE_N[0] / MASS_KG * 10 * env.cfg.control_dt
    np.testing.assert_allclose(v, [0, expected, 0], atol=1e-9)


def test_same_seed_same_goals_and_trajectory():
    def fly(seeds):
        env = make_env(n=len(seeds))
        env.reset(seeds=seeds)
        rng = np.random.default_rng(7)
        for _ in range(20):
            env.step(rng.uniform(-1, 1, (len(seeds), 6)))
        return env.goal_pos.copy(), env._state.copy()

    g1, s1 = fly([3, 4])
    g2, s2 = fly([3, 4])
    np.testing.assert_array_equal(g1, g2)
    np.testing.assert_array_equal(s1, s2)
    g3, _ = fly([5, 6])
    assert not np.allclose(g1, g3)


def test_goals_within_task_ranges_and_undock_is_fixed():
    env = AstrobeeEnv(EnvConfig(), num_envs=500, seed=0)
    assert np.abs(env.goal_pos).max() <= 0.5
    angles = np.degrees(np.linalg.norm(env.errors()[1:], axis=0))
    assert angles.max() < 82.0 and angles.max() > 40.0
    undock = AstrobeeEnv(EnvConfig(task=TaskConfig("undock")), num_envs=3)
    np.testing.assert_array_equal(undock.goal_pos, np.tile([0.5, 0, 0], (3, 1)))
    np.testing.assert_array_equal(undock.goal_quat, np.tile([1.0, 0, 0, 0], (3, 1)))


def test_timeout_is_truncation_and_auto_reset_restarts():
    cfg = EnvConfig(episode_length=5)
    env = AstrobeeEnv(cfg, num_envs=2)
    for _ in range(4):
        r = env.step(np.zeros((2, 6)))
        assert not r.truncated.any()
    r = env.step(np.zeros((2, 6)))
    assert r.truncated.all() and not r.terminated.any()
    assert set(r.info["episode"]) >= {"final_position_m", "final_orientation_deg", "success"}
    np.testing.assert_array_equal(env.step_count, 0)


def test_leaving_the_workspace_terminates():
    env = make_env(n=1, max_distance=0.51)
    env.reset(seeds=[0])
    env.goal_pos[:] = [0.5, 0, 0]
    for _ in range(200):
        r = env.step(np.array([[-1.0, 0, 0, 0, 0, 0]]))
        if r.terminated.any():
            break
    assert r.terminated[0] and not r.truncated[0]


@pytest.mark.parametrize(
    "bad", [np.zeros((4, 5)), np.zeros(6), np.full((4, 6), np.nan), np.full((4, 6), np.inf)]
)
def test_bad_actions_are_refused(bad):
    env = make_env()
    with pytest.raises(EnvError):
        env.step(bad)


def test_blown_up_state_terminates_flagged_and_finite():
    env = make_env(n=2)
    env._state[1, 8] = np.nan  # a NaN velocity, as a diverged simulation leaves it
    r = env.step(np.zeros((2, 6)))
    assert r.terminated.tolist() == [False, True]
    assert r.info["episode"]["diverged"].tolist() == [True]
    assert np.isfinite(r.obs).all() and np.isfinite(r.reward).all()


def test_domain_randomisation_changes_the_dynamics():
    def velocity(randomize, seed):
        cfg = EnvConfig(auto_reset=False, randomization=RandomizationConfig(enabled=randomize))
        env = AstrobeeEnv(cfg, num_envs=1)
        env.reset(seeds=[seed])
        for _ in range(5):
            env.step(np.array([[1.0, 1.0, 1.0, 0, 0, 0]]))  # no torque: the body keeps its attitude
        return env.qvel[0].copy(), env.dynamics[0]

    v_nominal, _ = velocity(False, 0)
    v_a, dyn_a = velocity(True, 0)
    v_b, dyn_b = velocity(True, 1)
    assert dyn_a != dyn_b
    assert not np.allclose(v_nominal, v_a) and not np.allclose(v_a, v_b)
    np.testing.assert_allclose(v_nominal[3:], 0.0, atol=1e-15)
    # Force / mass: a linear velocity scales with thrust / mass, which checks that mj_setConst took effect.
    np.testing.assert_allclose(v_a[:3] / v_nominal[:3], dyn_a.thrust / dyn_a.mass, rtol=1e-9)


def test_fixed_scales_for_robustness_evaluation():
    base = EnvConfig(auto_reset=False)
    heavy = dataclasses.replace(base, mass_scale=1.15, thrust_scale=0.85)
    vs = []
    for cfg in (base, heavy):
        env = AstrobeeEnv(cfg, num_envs=1)
        env.step(np.array([[1.0, 0, 0, 0, 0, 0]]))
        vs.append(env.qvel[0, 0])
    np.testing.assert_allclose(vs[1] / vs[0], 0.85 / 1.15, rtol=1e-9)


def test_batched_and_single_robot_give_identical_trajectories():
    seeds = [11, 12, 13]
    actions = np.random.default_rng(3).uniform(-1, 1, (30, 3, 6))
    batched = make_env(n=3)
    batched.reset(seeds=seeds)
    for a in actions:
        batched.step(a)
    for i, s in enumerate(seeds):
        single = make_env(n=1)
        single.reset(seeds=[s])
        for a in actions:
            single.step(a[i : i + 1])
        np.testing.assert_array_equal(single._state[0], batched._state[i])


def test_no_robots_is_refused_before_mujoco_sees_it():
    for bad in (0, -3, 1.5, True):
        with pytest.raises(EnvError, match="num_envs must be an integer >= 1"):
            AstrobeeEnv(num_envs=bad)
