"""Small rotation helpers shared by the sim (marker-based pose estimate) and the controller.

Quaternions are (w, x, y, z), unit norm. A rotation vector is axis * angle (rad),
angle in [0, pi], the representation of object orientation in the state vector.
"""

from __future__ import annotations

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
