import mujoco
import numpy as np
import pytest

from neuroflyer.envs.rotations import normalize, quat_mul, rotate_inverse, rotation_vector_error


def axis_angle_quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


@pytest.mark.parametrize(
    "axis, angle",
    [((0, 0, 1), np.pi / 2), ((1, 0, 0), 0.3), ((0, 1, 0), -1.0), ((1, 1, 0), 2.5), ((0, 0, 1), 0.0)],
)
def test_rotation_vector_of_hand_computed_rotations(axis, angle):
    goal = axis_angle_quat(axis, angle)
    r = rotation_vector_error(np.array([[1.0, 0, 0, 0]]), goal[None])[0]
    expected = np.asarray(axis, float) / np.linalg.norm(axis) * angle
    np.testing.assert_allclose(r, expected, atol=1e-12)


def test_rotation_vector_takes_the_short_way_round():
    # 270 degrees about z is -90 degrees the short way.
    r = rotation_vector_error(np.array([[1.0, 0, 0, 0]]), axis_angle_quat((0, 0, 1), 1.5 * np.pi)[None])[0]
    np.testing.assert_allclose(r, [0, 0, -np.pi / 2], atol=1e-12)
    # The double cover: q and -q are the same attitude, so the error is zero.
    q = axis_angle_quat((1, 2, 3), 0.7)
    np.testing.assert_allclose(rotation_vector_error(q[None], -q[None]), 0.0, atol=1e-12)


def test_rotation_vector_matches_mujoco_subquat():
    rng = np.random.default_rng(0)
    cur = normalize(rng.normal(size=(50, 4)))
    goal = normalize(rng.normal(size=(50, 4)))
    ours = rotation_vector_error(cur, goal)
    for i in range(50):
        ref = np.zeros(3)
        mujoco.mju_subQuat(ref, goal[i], cur[i])
        np.testing.assert_allclose(ours[i], ref, atol=1e-10)


def test_error_is_in_the_body_frame():
    # Robot yawed 90 degrees; a goal rotated further about world z is a body-z error...
    cur = axis_angle_quat((0, 0, 1), np.pi / 2)
    goal = quat_mul(axis_angle_quat((0, 0, 1), 0.2)[None], cur[None])[0]
    np.testing.assert_allclose(rotation_vector_error(cur[None], goal[None])[0], [0, 0, 0.2], atol=1e-12)
    # ...while a goal rolled about world x is, seen from the yawed body, a rotation about body -y.
    goal = quat_mul(axis_angle_quat((1, 0, 0), 0.2)[None], cur[None])[0]
    np.testing.assert_allclose(rotation_vector_error(cur[None], goal[None])[0], [0, -0.2, 0], atol=1e-12)


def test_rotate_inverse_is_mujocos_inverse_rotation():
    q = normalize(np.random.default_rng(1).normal(size=(10, 4)))
    v = np.random.default_rng(2).normal(size=(10, 3))
    expected = np.empty_like(v)
    for i in range(len(q)):
        conj = np.empty(4)
        mujoco.mju_negQuat(conj, q[i])
        mujoco.mju_rotVecQuat(expected[i], v[i], conj)
    np.testing.assert_allclose(rotate_inverse(q, v), expected, atol=1e-12)
    yaw = axis_angle_quat((0, 0, 1), np.pi / 2)[None]
    np.testing.assert_allclose(rotate_inverse(yaw, np.array([[0.0, 1, 0]])), [[1, 0, 0]], atol=1e-12)
