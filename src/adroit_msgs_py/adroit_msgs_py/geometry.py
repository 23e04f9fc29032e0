"""The one home of rotations: quaternions, rotation vectors, yaw, a tube's axis and heading.

Quaternions are (w, x, y, z), unit norm. A rotation vector is axis * angle (rad),
angle in [0, pi], the representation of object orientation in the state vector.
A tube's heading is the yaw of its axis on the table; a tube has no front, so
headings 180 deg apart are the same.
"""

from __future__ import annotations

import math

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors: `np.cross`'s products and differences, bit for bit, without
    its general-shape handling (which costs some 40 us a call, once per sim frame)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def quat_to_rotvec(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a unit quaternion (4,), choosing the angle in [0, pi]."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q)
    if q[0] < 0.0:
        q = -q
    s = np.linalg.norm(q[1:])
    if s < 1e-12:
        return 2.0 * q[1:]
    angle = 2.0 * np.arctan2(s, q[0])
    return q[1:] * (angle / s)


def rotvec_to_quat(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation vector (3,)."""
    r = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(r)
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * r)]) / np.linalg.norm([1.0, *(0.5 * r)])
    axis = r / angle
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * axis)])


def quat_from_x_axis(direction: np.ndarray) -> np.ndarray:
    """The minimal rotation (w, x, y, z) taking the world x axis onto `direction`.

    Two markers on a tube fix its axis but not its roll about that axis; this is
    the orientation estimate with zero roll.
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, d))
    if c < -1.0 + 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    axis = cross3(x, d)
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


def yaw_of_x_axis(quat_wxyz: np.ndarray) -> float:
    """Heading (rad) of the body x axis projected on the world xy plane."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64)
    ax = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)])
    return float(np.arctan2(ax[1], ax[0]))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of two (w, x, y, z) quaternions (4,)."""
    aw, ax, ay, az = (float(v) for v in a)
    bw, bx, by, bz = (float(v) for v in b)
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_rotate(quat_wxyz, vec) -> np.ndarray:
    """(3,) `vec` rotated by the unit (w, x, y, z) quaternion: q (0, v) q*."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    return quat_mul(quat_mul((w, x, y, z), (0.0, *vec)), (w, -x, -y, -z))[1:]


def tube_axis(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) unit vectors along a tube's axis (its body x) for (..., 3) rotation vectors."""
    r = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    safe = np.where(angle > 1e-12, angle, 1.0)
    k = np.where(angle > 1e-12, r / safe, 0.0)
    x = np.zeros_like(r)
    x[..., 0] = 1.0
    c, s = np.cos(angle), np.sin(angle)
    # Rodrigues: R e_x = e_x cos + (k x e_x) sin + k (k . e_x)(1 - cos).
    cross = np.stack([np.zeros_like(k[..., 0]), k[..., 2], -k[..., 1]], axis=-1)
    return x * c + cross * s + k * k[..., :1] * (1 - c)


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between (..., 3) unit vectors."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def heading_of_rotvec(rotvec: np.ndarray) -> float:
    """A tube's heading about world z, rad, in (-pi/2, pi/2] (a tube has no front)."""
    axis = tube_axis(rotvec)
    heading = math.atan2(float(axis[1]), float(axis[0]))
    if heading > math.pi / 2:
        heading -= math.pi
    elif heading <= -math.pi / 2:
        heading += math.pi
    return heading


def unwrapped_yaw_deg(rotvecs: np.ndarray) -> np.ndarray:
    """(T+1,) yaw (deg) of the body x axis for (T+1, 3) rotation vectors, unwrapped over time."""
    yaws = [yaw_of_x_axis(rotvec_to_quat(r)) for r in rotvecs]
    return np.degrees(np.unwrap(yaws))


def heading_distance_deg(a_deg: float, b_deg: float) -> float:
    """Angle between two tube headings, deg, in [0, 90]: a tube has no front, so headings
    180 deg apart are the same tube (89 deg and -89 deg are 2 deg apart)."""
    d = (a_deg - b_deg) % 180.0
    return min(d, 180.0 - d)
