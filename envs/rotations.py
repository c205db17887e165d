"""Batched quaternion maths, Hamilton convention (w, x, y, z) as in MuJoCo. Arrays carry a leading batch axis."""

from __future__ import annotations

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Express world vectors ``v`` in the body frame of unit quaternion ``q`` (i.e. R(q)^T v)."""
    w = q[..., :1]
    u = -q[..., 1:]  # the conjugate's vector part
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rotation_vector_error(q_cur: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """Body-frame rotation vector r with ``q_cur * exp(r) = q_goal``, along the shortest path (|r| <= pi).

    Equals MuJoCo's ``mju_subQuat(r, q_goal, q_cur)``. The sign flip on a negative scalar part picks the
    shorter of the two rotations that the double cover allows.
    """
    e = quat_mul(quat_conj(q_cur), q_goal)
    e = np.where(e[..., :1] < 0.0, -e, e)
    vec = e[..., 1:]
    sin_half = np.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(sin_half, e[..., :1])
    # angle / sin(angle/2) -> 2 as the angle -> 0; the series avoids 0/0 at the goal.
    safe = sin_half > 1e-12
    scale = np.where(safe, angle / np.where(safe, sin_half, 1.0), 2.0)
    return vec * scale


def normalize(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_from_rotation_vector(r: np.ndarray) -> np.ndarray:
    """exp(r): the unit quaternion of a rotation by |r| about r / |r| (identity for r = 0)."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    safe = angle > 1e-12
    # sin(angle/2) / angle -> 1/2 as the angle -> 0.
    scale = np.where(safe, np.sin(angle / 2.0) / np.where(safe, angle, 1.0), 0.5)
    return np.concatenate([np.cos(angle / 2.0), r * scale], axis=-1)
